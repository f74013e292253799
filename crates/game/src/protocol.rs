//! One copy of a study's protocol, for the page and for a native run: how each block's game
//! is set up, what a finished episode records, when the copilot learns, how long the pause
//! after an episode is, and what is kept of the copilot at a block's end. The page's study
//! driver calls these and only renders and forwards events; [`play_episode`] and
//! [`replay_session`] run the same protocol natively (`sa rehearse`, the reload on a page
//! whose stored copilot is behind its record, and the test that a page's session replays
//! bit for bit).
//!
//! Contract: a block's game is a pure function of the study, the plan, the block and the
//! copilot carried into it; an episode is a pure function of that game and the keys held at
//! each tick; so replaying a session's recorded keys from the study's starting copilot (or
//! from a checkpoint taken after some of its episodes) reproduces every executed action,
//! outcome, update count and the copilot itself bit for bit, or says where it does not.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::{Game, GameError, Keys};
use sa_agent::copilot::Copilot;
use sa_agent::sharing::SharingRule;
use sa_agent::weights;
use sa_episode::episode::{EpisodeRecord, Trajectory};
use sa_episode::pilots::decoding::share_by;
use sa_sim::Preset;
use sa_study::StudyDef;
use sa_study::plan::{Block, Plan};
use sa_study::record::{CopilotSnapshot, EpisodeLog, Session};

/// The game for `block` of `plan`, with the copilot carried over from the blocks before.
pub fn block_game(
    def: &StudyDef,
    plan: &Plan,
    block: usize,
    copilot: Copilot,
) -> Result<Game, GameError> {
    let b = plan.blocks.get(block).ok_or(GameError::NoBlock(block))?;
    let env = def.env();
    // Each block shares control by its own rule; the copilot carries over from block to block.
    let copilot = share_by(
        copilot,
        def.scene,
        Preset::Paper,
        def.sharing_in(b.condition),
    );
    let mut game = Game::with_env(
        env,
        b.condition.into(),
        def.alpha,
        copilot,
        plan.block_seed(b),
    )?;
    game.record_steps = true;
    game.learning = learns(def, b);
    game.between_episodes = f64::from(def.pause_between_episodes_s);
    Ok(game)
}

/// Whether the copilot learns from `block`'s episodes (the study's `learn_in`).
pub fn learns(def: &StudyDef, block: &Block) -> bool {
    def.learns_in(block.condition)
}

/// The record of a finished episode (page clock times in ms).
#[allow(clippy::too_many_arguments)]
pub fn episode_log(
    def: &StudyDef,
    participant: &str,
    block: &Block,
    episode: u32,
    r: &EpisodeRecord,
    steps: Trajectory,
    started_ms: f64,
    ended_ms: f64,
    game: &Game,
) -> EpisodeLog {
    let mut log = EpisodeLog::new(
        def,
        participant,
        block,
        episode,
        r,
        steps,
        started_ms,
        ended_ms,
    );
    if def.conditions.iter().any(|c| def.learns_in(*c)) {
        log.learner_wait_ms = Some(game.waited_s() * 1e3);
    }
    if block.condition.assisted() {
        log.sharing = Some(game.copilot.sharing());
        log.learned = game.learning;
        log.copilot_updates = Some(game.copilot.updates());
    }
    log
}

/// What is kept of the copilot at the end of a block it learned in: its weights, as the
/// participant leaves them.
pub fn block_snapshot(def: &StudyDef, block: usize, copilot: &Copilot) -> CopilotSnapshot {
    let (body, _) = weights::save(copilot, def.scene.name(), def.seed, def.alpha);
    CopilotSnapshot {
        block,
        updates: copilot.updates(),
        safetensors_base64: sa_study::base64::encode(&body),
    }
}

/// The pause after every episode, in seconds: the study's, in every condition and on every
/// device. The copilot's training on an assisted episode runs in the page's worker during
/// it; an episode whose training outlasts the pause waits for it, and the record says how
/// long (`learner_wait_ms`, see docs/study-schema.md), so the copilot each episode flies is
/// the one the record implies.
pub fn pause_s(def: &StudyDef) -> f64 {
    f64::from(def.pause_between_episodes_s)
}

/// Plays episode `episode` of `game` natively: one tick per call of `keys` (given the game
/// and the tick's index), page clock times from `t0_ms` at the scene's rate. Returns the
/// record and the steps; the episode's training is the caller's, after it makes the record
/// ([`train_after_episode`]).
pub fn play_episode(
    game: &mut Game,
    episode: u32,
    t0_ms: f64,
    mut keys: impl FnMut(&Game, usize) -> Keys,
) -> (EpisodeRecord, Trajectory) {
    game.restart_at(episode);
    let fps = f64::from(game.env().fps());
    let mut i = 0usize;
    loop {
        game.clock_ms = t0_ms + i as f64 * 1e3 / fps;
        let k = keys(game, i);
        let r = game.frame(1.0 / fps, k, u32::MAX);
        debug_assert_eq!(r.ticks, 1, "a tick's worth of time is one tick");
        i += 1;
        if let Some(rec) = r.finished {
            let steps = std::mem::take(&mut game.steps);
            return (rec, steps);
        }
    }
}

/// The training a finished episode owes, all at once: the same result as the page's
/// slices in the pause. Called after the episode's record is made ([`episode_log`]), as the
/// page makes it, so `copilot_updates` counts the updates before this episode's training.
pub fn train_after_episode(game: &mut Game) {
    game.frame(0.0, Keys::default(), u32::MAX);
}

#[derive(Debug, Error, PartialEq)]
pub enum ReplayError {
    #[error("the session's study cannot be played: {0}")]
    Study(#[from] GameError),
    #[error("episode {index} (block {block}, episode {episode}) is not in the plan")]
    NotInPlan {
        index: usize,
        block: usize,
        episode: u32,
    },
    #[error(
        "episode {index} (block {block}, episode {episode}) differs from its record at step {step}: {what}"
    )]
    Diverged {
        index: usize,
        block: usize,
        episode: u32,
        step: usize,
        what: String,
    },
}

/// What [`replay_session`] made: every episode's record as the protocol makes it again
/// (times from the recorded page clock), and the copilot after the last one's training.
pub struct Replayed {
    pub episodes: Vec<EpisodeLog>,
    /// What the page keeps of the copilot at the end of each block it learned in.
    pub snapshots: Vec<CopilotSnapshot>,
    pub copilot: Copilot,
}

/// Plays a recorded session's episodes from index `from` on again, in their recorded order,
/// from `copilot` (the study's starting copilot for `from = 0`, else one restored from a
/// checkpoint taken after episode `from - 1`'s training), each with the keys recorded at
/// each tick. Any difference from the record (an executed action, an observation, the length,
/// the outcome, the update count) is an error naming the first.
pub fn replay_session(s: &Session, copilot: Copilot, from: usize) -> Result<Replayed, ReplayError> {
    let def = &s.study;
    let plan = Plan::new(def, s.participant_number);
    let mut copilot = Some(copilot);
    let mut game: Option<(usize, Game)> = None;
    let mut out = Vec::new();
    let mut snapshots = Vec::new();
    for (index, e) in s.episodes.iter().enumerate().skip(from) {
        let not_in_plan = ReplayError::NotInPlan {
            index,
            block: e.block,
            episode: e.episode,
        };
        let Some(block) = plan.blocks.get(e.block).filter(|b| e.episode < b.episodes) else {
            return Err(not_in_plan);
        };
        if game.as_ref().is_none_or(|(b, _)| *b != e.block) {
            let c = match game.take() {
                Some((_, g)) => g.copilot,
                None => copilot.take().expect("the copilot is handed on"),
            };
            let g = block_game(def, &plan, e.block, c)?;
            game = Some((e.block, g));
        }
        let (_, g) = game.as_mut().expect("built above");
        let t = &e.trajectory;
        let diverged = |step: usize, what: String| ReplayError::Diverged {
            index,
            block: e.block,
            episode: e.episode,
            step,
            what,
        };
        let (rec, steps) = play_episode(
            g,
            e.episode,
            t.t_ms.first().copied().unwrap_or(0.0),
            |_, i| Keys::from_bits(t.keys.get(i).copied().unwrap_or(0)),
        );
        let mut log = episode_log(
            def,
            &s.participant,
            block,
            e.episode,
            &rec,
            steps,
            e.started_at_ms,
            e.ended_at_ms,
            g,
        );
        train_after_episode(g);
        log.trajectory.t_ms.clone_from(&t.t_ms);
        log.realtime = e.realtime;
        log.devices.clone_from(&e.devices);
        // A wait is the device's time, like the clock: the copilot it waited for is checked.
        log.learner_wait_ms = e.learner_wait_ms;
        if let Some(step) = first_difference(&log.trajectory, t) {
            return Err(diverged(step, "the replayed step differs".into()));
        }
        if log.outcome != e.outcome || log.length != e.length {
            return Err(diverged(
                t.len(),
                format!(
                    "it ended {} after {} steps, recorded {} after {}",
                    log.outcome.name(),
                    log.length,
                    e.outcome.name(),
                    e.length
                ),
            ));
        }
        if log.copilot_updates != e.copilot_updates || log.learned != e.learned {
            return Err(diverged(
                t.len(),
                format!(
                    "the copilot had made {:?} updates (learning {}), recorded {:?} ({})",
                    log.copilot_updates, log.learned, e.copilot_updates, e.learned
                ),
            ));
        }
        // Older records name no rule: those shared by equation 3.
        if log.sharing != e.sharing
            && !(e.sharing.is_none() && log.sharing == Some(SharingRule::Equation3))
        {
            return Err(diverged(
                t.len(),
                format!(
                    "the block shared control by {}, the record says {}",
                    log.sharing.map_or("none".into(), |r| r.name()),
                    e.sharing.map_or("none".into(), |r| r.name())
                ),
            ));
        }
        out.push(log);
        if e.episode + 1 == block.episodes && learns(def, block) {
            snapshots.push(block_snapshot(def, e.block, &g.copilot));
        }
    }
    let copilot = match game {
        Some((_, g)) => g.copilot,
        None => copilot.expect("no episode took it"),
    };
    Ok(Replayed {
        episodes: out,
        snapshots,
        copilot,
    })
}

/// Why a recorded session does not replay to its own record.
#[derive(Debug, Error)]
pub enum VerifyError {
    #[error("the session's copilot is a file only a page fetches")]
    CopilotFile,
    #[error("the session's copilot cannot be built: {0}")]
    Copilot(#[from] sa_episode::pilots::decoding::DecodingError),
    #[error(transparent)]
    Replay(#[from] ReplayError),
    #[error("episode {0} replays with a different record")]
    Episode(usize),
    #[error(
        "the copilot kept at the blocks' ends differs ({replayed} replayed, {recorded} recorded)"
    )]
    Snapshots { replayed: usize, recorded: usize },
}

/// Replays a recorded session from its study's starting copilot and checks that every
/// episode's record and every copilot kept at a block's end come out as recorded; returns
/// the learner as the page would have stored it at the end.
pub fn verify_session(s: &Session) -> Result<StoredLearner, VerifyError> {
    let start = super::solo::study_copilot(&s.study)?.ok_or(VerifyError::CopilotFile)?;
    let again = replay_session(s, start, 0)?;
    if again.episodes != s.episodes {
        let i = (0..s.episodes.len().max(again.episodes.len()))
            .find(|&i| again.episodes.get(i) != s.episodes.get(i))
            .unwrap_or(0);
        return Err(VerifyError::Episode(i));
    }
    if again.snapshots != s.copilots {
        return Err(VerifyError::Snapshots {
            replayed: again.snapshots.len(),
            recorded: s.copilots.len(),
        });
    }
    Ok(StoredLearner::of(s, &again.copilot))
}

/// The learner as a study page stores it once an episode's training has ended: how many of
/// the session's recorded episodes it has taken in, and its checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredLearner {
    pub episodes: usize,
    pub checkpoint_base64: String,
}

impl StoredLearner {
    pub fn of(s: &Session, copilot: &Copilot) -> StoredLearner {
        StoredLearner::from_checkpoint(s.episodes.len(), &copilot.checkpoint())
    }

    /// A learner's [`sa_agent::dqn::Learner::checkpoint`] after `episodes` recorded
    /// episodes (the page's worker stores it so).
    pub fn from_checkpoint(episodes: usize, checkpoint: &[u8]) -> StoredLearner {
        StoredLearner {
            episodes,
            checkpoint_base64: sa_study::base64::encode(checkpoint),
        }
    }

    /// FNV-1a of the checkpoint, in hex: what the page shows (`saStudy().learner_hash`) and
    /// `sa rehearse --replay` prints, to compare the two.
    pub fn fingerprint(&self) -> String {
        let mut h = sa_sim::hash::Fnv1a::default();
        h.bytes(self.checkpoint_base64.as_bytes());
        format!("{:016x}", h.finish())
    }
}

/// How a reopened page got its copilot back.
#[derive(Clone, Debug, PartialEq)]
pub enum Resumed {
    /// Nothing recorded yet: the study's starting copilot.
    Start,
    /// The stored learner covered every recorded episode.
    Stored,
    /// The recorded episodes from `from` on were replayed onto the stored learner (or onto
    /// the starting copilot, `from = 0`); `why` says why the stored one was not enough.
    Replayed { from: usize, why: String },
}

/// The copilot a reopened study page continues with, exactly as it was after the last
/// recorded episode's training: the stored learner when it covers the record, else the
/// episodes it lacks replayed onto it, or all of them onto `start` (the study's starting
/// copilot) when it is missing, unreadable or ahead of the record.
pub fn resume_copilot(
    s: &Session,
    mut start: Copilot,
    stored: Option<&str>,
) -> Result<(Copilot, Resumed), ReplayError> {
    let n = s.episodes.len();
    let (from, why) = match stored.map(read_stored) {
        None if n == 0 => return Ok((start, Resumed::Start)),
        None => (0, "no learner was stored".to_string()),
        Some(Err(e)) => (0, format!("the stored learner does not read: {e}")),
        Some(Ok(l)) if l.episodes > n => (
            0,
            format!(
                "the stored learner has taken in {} episodes, the record holds {n}",
                l.episodes
            ),
        ),
        Some(Ok(l)) => match sa_study::base64::decode(&l.checkpoint_base64)
            .ok_or_else(|| "the stored learner is not base64".to_string())
            .and_then(|b| start.restore(&b).map_err(|e| e.to_string()))
        {
            Ok(()) if l.episodes == n => return Ok((start, Resumed::Stored)),
            Ok(()) => (
                l.episodes,
                format!("the stored learner lacks {} episodes", n - l.episodes),
            ),
            Err(e) => (0, e),
        },
    };
    let r = replay_session(s, start, from)?;
    Ok((r.copilot, Resumed::Replayed { from, why }))
}

fn read_stored(text: &str) -> Result<StoredLearner, serde_json::Error> {
    serde_json::from_str(text)
}

/// The first step at which two trajectories differ in what the protocol decides (the
/// observation, the pilot's and the executed action, the override, the keys, the alpha);
/// the page clock is the page's. A missing step counts as a difference.
fn first_difference(a: &Trajectory, b: &Trajectory) -> Option<usize> {
    let n = a.len().max(b.len());
    (0..n).find(|&i| {
        a.obs.get(i) != b.obs.get(i)
            || a.pilot.get(i) != b.pilot.get(i)
            || a.action.get(i) != b.action.get(i)
            || a.overrode.get(i) != b.overrode.get(i)
            || a.keys.get(i) != b.keys.get(i)
            || a.alpha.get(i).map(|x| x.to_bits()) != b.alpha.get(i).map(|x| x.to_bits())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rehearsal::{Model, PilotHands, rehearse};
    use crate::solo::study_copilot;
    use sa_episode::pilots::keyboard::Cohort;
    use sa_study::definition::Condition;

    /// The shipped lander study, short: a practice episode, then 10 episodes a block of up
    /// to 500 ticks, so the copilot's replay passes its 1,000 transitions and it trains.
    fn short_study() -> StudyDef {
        let mut def = StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json"))
            .expect("shipped");
        def.practice_episodes = 1;
        def.episodes_per_condition = 10;
        def.max_episode_steps = Some(500);
        def
    }

    fn hands(def: &StudyDef, seed: u64) -> PilotHands {
        Model::Keyboard(Cohort::default()).hands(def, seed).unwrap()
    }

    fn start(def: &StudyDef) -> Copilot {
        study_copilot(def).unwrap().expect("the shipped copilot")
    }

    fn rehearsed(def: &StudyDef) -> (Session, Copilot) {
        rehearse(
            def,
            "R1",
            0,
            "keyboard",
            &mut hands(def, 7),
            start(def),
            "t",
        )
        .unwrap()
    }

    fn truncated(s: &Session, n: usize) -> Session {
        let mut t = s.clone();
        t.episodes.truncate(n);
        t
    }

    /// The page once kept the weights but not the replay: after a reload the copilot learned
    /// nothing until the replay refilled, so a reload changed what it learned. Whatever the
    /// page has stored when it is reopened (the learner after the last episode, one that lags
    /// an episode behind, a corrupt one, none), it continues with the copilot it had.
    /// The page records `copilot_updates` before the episode's own training and the native
    /// protocol recorded it after, so `sa rehearse --replay` refused every exported session
    /// in which the copilot had learned.
    #[test]
    fn copilot_updates_count_the_training_before_the_episode_as_the_page_records_them() {
        let def = short_study();
        let (whole, copilot) = rehearsed(&def);
        let pretrained = start(&def).updates();
        let learned: Vec<&EpisodeLog> = whole.episodes.iter().filter(|e| e.learned).collect();
        assert!(learned.len() >= 2);
        // The first learning episode's record is made before any of this session's training.
        assert_eq!(learned[0].copilot_updates, Some(pretrained));
        let last = learned.last().unwrap().copilot_updates.unwrap();
        assert!(last > pretrained, "the copilot trained within the block");
        assert!(copilot.updates() > last, "and after its last episode");
        // A page's export replays: the same counts, recorded the page's way.
        let replayed = replay_session(&whole, start(&def), 0).unwrap();
        assert_eq!(replayed.copilot.updates(), copilot.updates());
    }

    #[test]
    fn a_reload_mid_block_ends_with_the_same_copilot_bit_for_bit() {
        let def = short_study();
        let (whole, copilot) = rehearsed(&def);
        let assisted: Vec<usize> = (0..whole.episodes.len())
            .filter(|&i| whole.episodes[i].condition == Condition::PilotCopilot)
            .collect();
        // The reload comes after two episodes' training, in the assisted block.
        let pretrained = start(&def).updates();
        let updates = |i: usize| whole.episodes[i].copilot_updates.unwrap();
        let k = *assisted
            .iter()
            .find(|&&i| updates(i) > pretrained)
            .expect("the copilot trains in the assisted block");
        let k = k + 1;
        assert!(whole.episodes[k].condition == Condition::PilotCopilot);
        assert!(
            copilot.updates() > updates(k),
            "and trains after the reload"
        );
        let before = truncated(&whole, k);
        let at_k = replay_session(&before, start(&def), 0).unwrap().copilot;
        let behind = replay_session(&truncated(&whole, k - 1), start(&def), 0)
            .unwrap()
            .copilot;
        let stored =
            |s: &Session, c: &Copilot| serde_json::to_string(&StoredLearner::of(s, c)).unwrap();
        let cases = [
            (Some(stored(&before, &at_k)), Resumed::Stored),
            (
                Some(stored(&truncated(&whole, k - 1), &behind)),
                Resumed::Replayed {
                    from: k - 1,
                    why: "the stored learner lacks 1 episodes".into(),
                },
            ),
            (
                Some("{\"episodes\": 3, \"checkpoint_base64\": \"AAAA\"}".into()),
                Resumed::Replayed {
                    from: 0,
                    why: String::new(),
                },
            ),
            (
                None,
                Resumed::Replayed {
                    from: 0,
                    why: "no learner was stored".into(),
                },
            ),
        ];
        for (text, expected) in cases {
            let (resumed, how) = resume_copilot(&before, start(&def), text.as_deref()).unwrap();
            match (&how, &expected) {
                (Resumed::Replayed { from: a, .. }, Resumed::Replayed { from: b, why })
                    if why.is_empty() =>
                {
                    assert_eq!(a, b)
                }
                _ => assert_eq!(how, expected),
            }
            assert_eq!(resumed.checkpoint(), at_k.checkpoint(), "{how:?}");
            let rest = replay_session(&whole, resumed, k).unwrap();
            assert_eq!(rest.copilot.checkpoint(), copilot.checkpoint(), "{how:?}");
        }
    }

    /// What the page records, the protocol makes again from the recorded keys: every
    /// episode's record and the copilot, bit for bit; and a rehearsed session is a complete,
    /// honest one (it would earn its code).
    #[test]
    fn a_rehearsed_session_replays_bit_for_bit() {
        let def = short_study();
        let (s, copilot) = rehearsed(&def);
        let again = replay_session(&s, start(&def), 0).unwrap();
        assert_eq!(again.episodes, s.episodes);
        assert_eq!(again.snapshots, s.copilots);
        assert_eq!(again.copilot.checkpoint(), copilot.checkpoint());
        sa_study::verify::earned(&s, &def).unwrap();
        assert_eq!(s.copilots.len(), 1, "kept after the one block it learns in");
        // A changed key is found, with its step.
        let mut forged = s.clone();
        let i = forged.episodes.len() - 1;
        forged.episodes[i].trajectory.keys[5] ^= 0b100;
        let Err(e) = replay_session(&forged, start(&def), 0) else {
            panic!("a forged key replays")
        };
        assert!(
            matches!(e, ReplayError::Diverged { index, .. } if index == i),
            "{e}"
        );
    }

    /// `sa rehearse --replay`'s check: a session verifies to the learner it ended with, and
    /// a forged outcome or a dropped block-end snapshot is named.
    #[test]
    fn a_forged_record_or_a_missing_snapshot_does_not_verify() {
        use sa_sim::Outcome;
        let def = short_study();
        let (s, copilot) = rehearsed(&def);
        let learner = verify_session(&s).unwrap();
        assert_eq!(learner, StoredLearner::of(&s, &copilot));
        let mut forged = s.clone();
        let last = forged.episodes.len() - 1;
        forged.episodes[last].outcome = if forged.episodes[last].outcome == Outcome::Success {
            Outcome::Crash
        } else {
            Outcome::Success
        };
        let e = verify_session(&forged).unwrap_err();
        assert!(
            matches!(e, VerifyError::Replay(ReplayError::Diverged { index, .. }) if index == last),
            "{e}"
        );
        let mut dropped = s.clone();
        dropped.copilots.clear();
        assert!(matches!(
            verify_session(&dropped),
            Err(VerifyError::Snapshots {
                replayed: 1,
                recorded: 0
            })
        ));
    }

    /// The study comparing the two rules: each assisted block shares control by its own rule,
    /// records it, and the session replays bit for bit; a record that names the other rule
    /// is refused.
    #[test]
    fn a_rule_comparison_session_replays_bit_for_bit_and_names_each_blocks_rule() {
        let mut def = StudyDef::parse(include_str!(
            "../../../assets/studies/lander-assist-rules.json"
        ))
        .expect("shipped");
        def.practice_episodes = 1;
        def.episodes_per_condition = 4;
        def.max_episode_steps = Some(300);
        let (s, copilot) = rehearsed(&def);
        let rule = |c: Condition| {
            s.episodes
                .iter()
                .filter(|e| e.condition == c)
                .map(|e| e.sharing.map(|r| r.name()))
                .collect::<std::collections::BTreeSet<_>>()
        };
        assert_eq!(rule(Condition::Pilot), [None].into());
        assert_eq!(
            rule(Condition::PilotCopilot),
            [Some("equation3".into())].into()
        );
        assert_eq!(
            rule(Condition::PilotIntervention),
            [Some("intervention-goal-average".into())].into()
        );
        // Intervention keeps the participant's action unless it steps in: every step it
        // overrode is flagged, and the others ran the participant's action.
        let mut stepped_in = 0;
        for e in s
            .episodes
            .iter()
            .filter(|e| e.condition == Condition::PilotIntervention)
        {
            let t = &e.trajectory;
            for i in 0..t.len() {
                assert_eq!(t.overrode[i], t.action[i] != t.pilot[i]);
                stepped_in += usize::from(t.overrode[i]);
            }
        }
        assert!(stepped_in > 0, "the copilot intervened at least once");
        let again = replay_session(&s, start(&def), 0).unwrap();
        assert_eq!(again.episodes, s.episodes);
        assert_eq!(again.copilot.checkpoint(), copilot.checkpoint());
        let mut forged = s.clone();
        let i = forged
            .episodes
            .iter()
            .position(|e| e.condition == Condition::PilotIntervention)
            .unwrap();
        forged.episodes[i].sharing = Some(SharingRule::Equation3);
        assert!(replay_session(&forged, start(&def), 0).is_err());
    }
}
