//! Recorded sessions for tests: real episodes flown from their plan seeds, so that the
//! analysis, the receiver and the replay checks see records that reproduce.

use super::StudyDef;
use super::plan::Plan;
use super::record::{Answers, EpisodeLog, Platform, Session};
use sa_episode::episode::Trajectory;

/// A small session with `n` episodes per block, for tests here and in the analysis.
/// Its episodes are real: flown from their plan seeds by the heuristic lander (which
/// lands) when `lands(block, episode)`, else by the no-op pilot (which falls), so the
/// analysis's replay reproduces them.
pub fn session_with(
    participant: &str,
    number: u64,
    n: u32,
    lands: impl Fn(usize, u32) -> bool,
) -> Session {
    let mut def =
        StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
    def.practice_episodes = 1;
    def.episodes_per_condition = n;
    flown(def, participant, number, lands)
}

/// A session of `def` landing every other episode (see [`session_with`]).
pub fn session_with_def(def: StudyDef, participant: &str, number: u64) -> Session {
    flown(def, participant, number, |_, ep| ep % 2 == 0)
}

fn flown(
    def: StudyDef,
    participant: &str,
    number: u64,
    lands: impl Fn(usize, u32) -> bool,
) -> Session {
    use sa_episode::episode::{Episode, EpisodeRecord};
    use sa_episode::pilots::HeuristicLander;
    let mut s = Session::new(
        def.clone(),
        participant.into(),
        number,
        Platform::default(),
        "2026-12-13T10:00:00Z".into(),
    );
    let plan = Plan::new(&def, number);
    let mut env = def.env();
    let space = env.action_space();
    for b in &plan.blocks {
        for ep in 0..b.episodes {
            let seed = plan.episode_seed(b, ep);
            let mut episode = Episode::begin(env.as_mut(), ep, seed);
            let mut t = Trajectory::default();
            while episode.outcome().is_none() {
                let action = if lands(b.index, ep) {
                    HeuristicLander.act(episode.obs(), env.goal()[0], space)
                } else {
                    env.noop_action()
                };
                t.t_ms.push(t.len() as f64 * 20.0);
                t.obs.push(episode.obs().to_vec());
                t.pilot.push(action as u8);
                t.action.push(action as u8);
                t.overrode.push(false);
                t.keys.push(if action == 1 { 0 } else { 4 });
                t.alpha.push(def.alpha);
                episode.step(env.as_mut(), action, None);
            }
            let r: EpisodeRecord = episode.record(env.as_ref(), None).unwrap();
            s.episodes
                .push(EpisodeLog::new(&def, participant, b, ep, &r, t, 0.0, 10.0));
        }
    }
    s
}

/// [`session_with`] landing every other episode.
pub fn session(participant: &str, number: u64, n: u32) -> Session {
    session_with(participant, number, n, |_, ep| ep % 2 == 0)
}

/// [`session`] of number 1 with 2 episodes per block, taken to its end: consented,
/// instructed, every questionnaire answered (no items) and marked complete.
pub fn finished(participant: &str) -> Session {
    let mut s = session(participant, 1, 2);
    s.consented_at = Some("t".into());
    s.instructed_at = Some("t".into());
    let answers = |after_block| Answers {
        after_block,
        condition: None,
        at: "t".into(),
        likert: Default::default(),
        text: Default::default(),
    };
    let plan = Plan::new(&s.study, 1);
    for b in plan.blocks.iter().filter(|b| b.questionnaire) {
        s.answers.push(answers(Some(b.index)));
    }
    s.answers.push(answers(None));
    s.completed_at = Some("t".into());
    s
}
