//! The checks a recorded session goes through before the analysis counts any of it or the
//! receiver answers its completion code: one copy, shared by both.
//!
//! Contract: nothing recorded is trusted. An episode counts only if its (block, episode) is
//! inside the plan and recorded once, its seed is the one the plan gives that episode, its
//! actions are inside the scene's action space, and its replay from that seed through the
//! one episode step reproduces every recorded observation and the recorded outcome bit for
//! bit; success and crash are read from the replay. [`earned`] adds what a completion code
//! needs: the study as served (up to what its links may change), every planned episode and
//! questionnaire present, and every episode, practice included, counted.

use super::problem::{EpisodeId, Mismatch, Problem};
use std::collections::BTreeSet;

use super::StudyError;
use super::definition::StudyDef;
use super::plan::{BlockKind, Plan, Stage};
use super::record::{EpisodeLog, Session};
use sa_episode::episode::replay;
use sa_sim::{Outcome, SceneView};

/// An episode that passed every check, with what its replay produced.
pub struct Counted<'a> {
    pub episode: &'a EpisodeLog,
    pub outcome: Outcome,
    /// The hull's (or drone's) position at the reset and after each step, when asked for.
    pub path: Vec<[f32; 2]>,
    /// The scene at the reset, when paths are asked for.
    pub first: Option<SceneView>,
}

/// What the checks of one session found.
pub struct Verified<'a> {
    pub counted: Vec<Counted<'a>>,
    /// Episodes refused before their replay, or counted with a correction, and why.
    pub problems: Vec<Problem>,
    /// Episodes whose replay did not reproduce the record (not counted).
    pub mismatches: Vec<Mismatch>,
    /// Episodes replayed.
    pub replayed: usize,
}

/// Which blocks' episodes to check.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Blocks {
    /// The test blocks (what the statistics count).
    Test,
    /// Every block, practice too (what a completion code needs).
    All,
}

/// Checks a session's episodes (see the module contract).
pub fn verify_episodes(s: &Session, blocks: Blocks, keep_paths: bool) -> Verified<'_> {
    let scene = s.study.scene;
    let n_actions = scene.spec().actions.len();
    let plan = Plan::new(&s.study, s.participant_number);
    let mut env = s.study.env();
    let mut out = Verified {
        counted: Vec::new(),
        problems: Vec::new(),
        mismatches: Vec::new(),
        replayed: 0,
    };
    let mut seen = BTreeSet::new();
    for e in s
        .episodes
        .iter()
        .filter(|e| blocks == Blocks::All || e.block_kind == BlockKind::Test)
    {
        let name = EpisodeId {
            session: s.session_id.clone(),
            block: e.block,
            episode: e.episode,
        };
        let Some(block) = plan
            .blocks
            .get(e.block)
            .filter(|b| e.episode < b.episodes && b.kind == e.block_kind)
        else {
            out.problems.push(Problem::NotInPlan(name));
            continue;
        };
        if !seen.insert((e.block, e.episode)) {
            out.problems.push(Problem::RecordedTwice(name));
            continue;
        }
        let planned = plan.episode_seed(block, e.episode);
        if e.seed != planned {
            out.problems.push(Problem::SeedNotPlanned {
                episode: name,
                seed: e.seed,
                planned,
            });
            continue;
        }
        if let Some(a) = e
            .trajectory
            .action
            .iter()
            .find(|&&a| usize::from(a) >= n_actions)
        {
            out.problems.push(Problem::ActionOutOfRange {
                episode: name,
                action: *a,
                actions: n_actions,
            });
            continue;
        }
        out.replayed += 1;
        let position = |v: &SceneView| match v {
            SceneView::Lander(l) => [l.hull.x, l.hull.y],
            SceneView::Quadrotor(q) => [q.pos[0], q.pos[1]],
        };
        let mut first = None;
        let mut path = Vec::new();
        let outcome = replay(env.as_mut(), e.seed, &e.trajectory, |env| {
            if keep_paths {
                let view = env.view();
                path.push(position(&view));
                first.get_or_insert(view);
            }
        });
        let outcome = match outcome {
            Ok(Some(o)) if o == e.outcome => o,
            _ => {
                out.mismatches.push(Mismatch {
                    episode: name,
                    seed: e.seed,
                });
                continue;
            }
        };
        let (success, crash) = (outcome == Outcome::Success, outcome.is_crash());
        if (e.success, e.crash) != (success, crash) {
            out.problems.push(Problem::FlagsDisagree {
                episode: name.clone(),
                success: e.success,
                crash: e.crash,
                replayed: outcome,
            });
        }
        out.counted.push(Counted {
            episode: e,
            outcome,
            path,
            first,
        });
    }
    out
}

/// Whether a session earned its study's completion code: [`ran_served`] and
/// [`episodes_check_out`]. The error says what is missing, for the receiver's log
/// (participants are told only that no code came).
pub fn earned(s: &Session, served: &StudyDef) -> Result<(), StudyError> {
    ran_served(s, served)?;
    episodes_check_out(s)
}

/// The cheap half of [`earned`], read from the header alone: the session ran `served` (the
/// study file the receiver holds) up to the fields its links may change.
pub fn ran_served(s: &Session, served: &StudyDef) -> Result<(), StudyError> {
    let no = |m: String| Err(StudyError::NotEarned(m));
    if s.study.id != served.id {
        return no(format!(
            "it ran study '{}', not '{}'",
            s.study.id, served.id
        ));
    }
    let changed: Vec<String> = served
        .differing_fields(&s.study)
        .into_iter()
        .filter(|f| !served.link_may_change(f))
        .collect();
    if !changed.is_empty() {
        return no(format!(
            "it ran other settings than the study file, in fields its links may not change: {}",
            changed.join(", ")
        ));
    }
    Ok(())
}

/// The costly half of [`earned`]: the session reached the end of its plan, and every
/// planned episode is recorded once and passes [`verify_episodes`] (a replay of each). What
/// it reads of the header is the plan (study and participant number, which a session's
/// pieces cannot change) and `completed_at`, so a caller may keep its answer until an item
/// is added or the session is marked complete.
pub fn episodes_check_out(s: &Session) -> Result<(), StudyError> {
    let no = |m: String| Err(StudyError::NotEarned(m));
    let plan = Plan::new(&s.study, s.participant_number);
    if s.completed_at.is_none()
        || s.stage(&plan, !s.study.final_questions.is_empty()) != Stage::Complete
    {
        return no("it has not reached the end of its plan".into());
    }
    let planned: usize = plan.blocks.iter().map(|b| b.episodes as usize).sum();
    let v = verify_episodes(s, Blocks::All, false);
    if let Some(p) = v.problems.first() {
        return no(p.to_string());
    }
    if let Some(m) = v.mismatches.first() {
        return no(format!("{m}: the replay did not reproduce the record"));
    }
    if v.counted.len() != planned || s.episodes.len() != planned {
        return no(format!(
            "{} of its plan's {planned} episodes are recorded and check out",
            v.counted.len()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{finished, session};

    #[test]
    fn a_whole_honest_session_earns_its_code() {
        let s = finished("E1");
        let served = s.study.clone();
        earned(&s, &served).unwrap();
    }

    /// The receiver once answered the code to a made-up session carrying a one-block,
    /// one-episode study of its own under the real study's id.
    #[test]
    fn a_session_with_its_own_short_study_earns_nothing() {
        let mut s = finished("E1");
        let mut served = s.study.clone();
        served.episodes_per_condition = 30;
        let e = earned(&s, &served).unwrap_err().to_string();
        assert!(e.contains("episodes_per_condition"), "{e}");
        // Opened to links, the field may differ.
        served.url_overrides = vec!["episodes".into()];
        s.study.url_overrides = served.url_overrides.clone();
        earned(&s, &served).unwrap();
    }

    #[test]
    fn a_missing_copied_or_reseeded_episode_earns_nothing() {
        let s = finished("E1");
        let served = s.study.clone();
        let mut short = s.clone();
        short.episodes.pop();
        assert!(earned(&short, &served).is_err());
        let mut copied = s.clone();
        let last = copied.episodes.len() - 1;
        copied.episodes[last] = copied.episodes[last - 1].clone();
        assert!(earned(&copied, &served).is_err());
        let mut reseeded = s.clone();
        reseeded.episodes[0].seed ^= 1;
        let e = earned(&reseeded, &served).unwrap_err().to_string();
        assert!(e.contains("seed"), "{e}");
        let mut empty = s.clone();
        empty.episodes[0].trajectory.clear();
        empty.episodes[0].length = 0;
        assert!(earned(&empty, &served).is_err());
    }

    /// Four copies of one seed's episode once counted as four episodes.
    #[test]
    fn an_episode_under_another_plan_seed_is_not_counted() {
        let mut s = session("S1", 1, 3);
        let test: Vec<usize> = (0..s.episodes.len())
            .filter(|&i| s.episodes[i].block_kind == BlockKind::Test)
            .collect();
        let copy = s.episodes[test[0]].clone();
        for &i in &test[1..3] {
            let mut c = copy.clone();
            c.episode = s.episodes[i].episode;
            s.episodes[i] = c;
        }
        let v = verify_episodes(&s, Blocks::Test, false);
        assert_eq!(v.counted.len(), test.len() - 2);
        assert_eq!(
            v.problems
                .iter()
                .filter(|p| matches!(p, Problem::SeedNotPlanned { .. }))
                .count(),
            2,
            "{:?}",
            v.problems
        );
    }
}
