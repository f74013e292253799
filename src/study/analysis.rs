//! The analysis of a user study: per-participant rates, the repeated-measures ANOVA with
//! the copilot's presence as the factor, per-participant binomial tests against the solo
//! copilot, questionnaire summaries, and the data behind the paper's user-study figures.
//!
//! Contract: practice episodes never enter the statistics. A participant counts in the
//! ANOVA only if they flew both the solo and the assisted condition; the binomial tests use
//! the solo copilot's success (or crash) rate pooled over every participant's copilot
//! block. Every recorded trajectory is replayed through the simulator, and a replay that
//! does not reproduce the recorded observations is reported, never hidden.

use std::collections::BTreeMap;

use serde::Serialize;

use super::definition::{Condition, ItemKind};
use super::plan::BlockKind;
use super::record::{EpisodeLog, Session};
use crate::episode::replay;
use crate::sim::{SceneKind, SceneView, make_env_limited};
use crate::stats::{Anova, binom_test_two_sided, mean, rm_anova, std_err};

#[derive(Clone, Debug, Serialize)]
pub struct ParticipantRates {
    pub participant: String,
    pub condition: Condition,
    pub episodes: u32,
    pub successes: u32,
    pub crashes: u32,
    /// Executed-action changes per step.
    pub action_change_rate: f64,
}

impl ParticipantRates {
    pub fn success(&self) -> f64 {
        f64::from(self.successes) / f64::from(self.episodes.max(1))
    }
    pub fn crash(&self) -> f64 {
        f64::from(self.crashes) / f64::from(self.episodes.max(1))
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct ConditionSummary {
    pub condition: Condition,
    pub participants: usize,
    pub episodes: u32,
    pub success_mean: f64,
    pub success_se: f64,
    pub crash_mean: f64,
    pub crash_se: f64,
    pub action_change_mean: f64,
    pub action_change_se: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct BinomialRow {
    pub participant: String,
    pub measure: &'static str,
    pub k: u32,
    pub n: u32,
    /// The solo copilot's pooled rate tested against.
    pub p0: f64,
    pub p_value: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct ItemSummary {
    /// The condition of the block it followed, or "final".
    pub after: String,
    pub item: String,
    pub answers: usize,
    pub mean: f64,
    pub se: f64,
    pub median: f64,
    /// Counts of 1..=7.
    pub counts: [u32; 7],
}

/// One plotted episode, replayed through the simulator.
#[derive(Clone, Debug, Serialize)]
pub struct PathSample {
    pub participant: String,
    pub condition: Condition,
    pub seed: u64,
    /// Lander hull or quadrotor position (x, y), metres.
    pub path: Vec<[f32; 2]>,
    /// The terrain surface (lander) of the episode's seed.
    pub terrain: Vec<[f32; 2]>,
    pub pad: [f32; 2],
    pub success: bool,
    pub crash: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct SceneAnalysis {
    pub scene: SceneKind,
    pub studies: Vec<String>,
    pub participants: Vec<String>,
    pub rates: Vec<ParticipantRates>,
    pub conditions: Vec<ConditionSummary>,
    /// Solo pilot vs pilot + copilot, over participants who flew both.
    pub anova_success: Option<Anova>,
    pub anova_crash: Option<Anova>,
    pub anova_participants: usize,
    pub binomial: Vec<BinomialRow>,
    pub questionnaire: Vec<ItemSummary>,
    pub paths: Vec<PathSample>,
    /// Episodes whose replay did not reproduce the recorded observations.
    pub replay_mismatches: Vec<String>,
    pub replayed: usize,
}

/// Several files may hold the same session (an upload and a download): keep the most
/// complete copy of each, and say which were dropped as duplicates.
pub fn dedupe(sessions: Vec<Session>) -> (Vec<Session>, Vec<String>) {
    let mut by_id: BTreeMap<String, Session> = BTreeMap::new();
    let mut notes = Vec::new();
    for s in sessions {
        match by_id.get(&s.session_id) {
            Some(prev) => {
                let keep_new = (s.episodes.len(), s.answers.len(), s.completed_at.is_some())
                    > (
                        prev.episodes.len(),
                        prev.answers.len(),
                        prev.completed_at.is_some(),
                    );
                notes.push(format!(
                    "{} appears more than once; kept the copy with {} episodes",
                    s.session_id,
                    if keep_new {
                        s.episodes.len()
                    } else {
                        prev.episodes.len()
                    }
                ));
                if keep_new {
                    by_id.insert(s.session_id.clone(), s);
                }
            }
            None => {
                by_id.insert(s.session_id.clone(), s);
            }
        }
    }
    (by_id.into_values().collect(), notes)
}

fn rates_of(participant: &str, condition: Condition, eps: &[&EpisodeLog]) -> ParticipantRates {
    let steps: u64 = eps.iter().map(|e| u64::from(e.length)).sum();
    let changes: u64 = eps
        .iter()
        .map(|e| u64::from(e.trajectory.action_changes()))
        .sum();
    ParticipantRates {
        participant: participant.to_string(),
        condition,
        episodes: eps.len() as u32,
        successes: eps.iter().filter(|e| e.success).count() as u32,
        crashes: eps.iter().filter(|e| e.crash).count() as u32,
        action_change_rate: changes as f64 / steps.max(1) as f64,
    }
}

/// Analyses every scene present in `sessions` (deduplicated first by the caller).
/// `paths_per_condition` bounds how many episodes per condition are kept for the figure.
pub fn analyze(sessions: &[Session], paths_per_condition: usize) -> Vec<SceneAnalysis> {
    let mut scenes: Vec<SceneKind> = sessions.iter().map(|s| s.study.scene).collect();
    scenes.sort_by_key(|s| s.name());
    scenes.dedup();
    scenes
        .into_iter()
        .map(|scene| {
            let group: Vec<&Session> = sessions.iter().filter(|s| s.study.scene == scene).collect();
            analyze_scene(scene, &group, paths_per_condition)
        })
        .collect()
}

fn analyze_scene(
    scene: SceneKind,
    group: &[&Session],
    paths_per_condition: usize,
) -> SceneAnalysis {
    let mut studies: Vec<String> = group.iter().map(|s| s.study.id.clone()).collect();
    studies.sort();
    studies.dedup();
    let participants: Vec<String> = group.iter().map(|s| s.participant.clone()).collect();
    let mut rates = Vec::new();
    for s in group {
        for c in Condition::ALL {
            let eps: Vec<&EpisodeLog> = s
                .episodes
                .iter()
                .filter(|e| e.block_kind == BlockKind::Test && e.condition == c)
                .collect();
            if !eps.is_empty() {
                rates.push(rates_of(&s.participant, c, &eps));
            }
        }
    }
    let conditions = Condition::ALL
        .into_iter()
        .filter_map(|c| {
            let rs: Vec<&ParticipantRates> = rates.iter().filter(|r| r.condition == c).collect();
            if rs.is_empty() {
                return None;
            }
            let col = |f: &dyn Fn(&ParticipantRates) -> f64| {
                rs.iter().map(|r| f(r)).collect::<Vec<f64>>()
            };
            let (s, k, a) = (
                col(&ParticipantRates::success),
                col(&ParticipantRates::crash),
                col(&|r: &ParticipantRates| r.action_change_rate),
            );
            Some(ConditionSummary {
                condition: c,
                participants: rs.len(),
                episodes: rs.iter().map(|r| r.episodes).sum(),
                success_mean: mean(&s),
                success_se: std_err(&s),
                crash_mean: mean(&k),
                crash_se: std_err(&k),
                action_change_mean: mean(&a),
                action_change_se: std_err(&a),
            })
        })
        .collect();
    // Within-subject table: [solo, assisted] per participant who flew both.
    let paired: Vec<(&ParticipantRates, &ParticipantRates)> = participants
        .iter()
        .filter_map(|p| {
            let find = |c| {
                rates
                    .iter()
                    .find(|r| &r.participant == p && r.condition == c)
            };
            Some((find(Condition::Pilot)?, find(Condition::PilotCopilot)?))
        })
        .collect();
    let table = |f: fn(&ParticipantRates) -> f64| -> Vec<Vec<f64>> {
        paired.iter().map(|(a, b)| vec![f(a), f(b)]).collect()
    };
    let anova_success = rm_anova(&table(ParticipantRates::success));
    let anova_crash = rm_anova(&table(ParticipantRates::crash));
    let anova_participants = paired.len();
    // The solo copilot's pooled rates.
    let solo: Vec<&ParticipantRates> = rates
        .iter()
        .filter(|r| r.condition == Condition::Copilot)
        .collect();
    let solo_n: u32 = solo.iter().map(|r| r.episodes).sum();
    let mut binomial = Vec::new();
    if solo_n > 0 {
        let p_success =
            f64::from(solo.iter().map(|r| r.successes).sum::<u32>()) / f64::from(solo_n);
        let p_crash = f64::from(solo.iter().map(|r| r.crashes).sum::<u32>()) / f64::from(solo_n);
        for r in rates
            .iter()
            .filter(|r| r.condition == Condition::PilotCopilot)
        {
            for (measure, k, p0) in [
                ("success", r.successes, p_success),
                ("crash", r.crashes, p_crash),
            ] {
                binomial.push(BinomialRow {
                    participant: r.participant.clone(),
                    measure,
                    k,
                    n: r.episodes,
                    p0,
                    p_value: binom_test_two_sided(u64::from(k), u64::from(r.episodes), p0),
                });
            }
        }
    }
    let questionnaire = summarize_answers(group);
    let (paths, replay_mismatches, replayed) = replay_all(scene, group, paths_per_condition);
    SceneAnalysis {
        scene,
        studies,
        participants,
        rates,
        conditions,
        anova_success,
        anova_crash,
        anova_participants,
        binomial,
        questionnaire,
        paths,
        replay_mismatches,
        replayed,
    }
}

fn summarize_answers(group: &[&Session]) -> Vec<ItemSummary> {
    let mut values: BTreeMap<(String, String), Vec<u8>> = BTreeMap::new();
    for s in group {
        for a in &s.answers {
            let after = match a.after_block {
                None => "final".to_string(),
                Some(_) => a.condition.map_or("block", |c| c.name()).to_string(),
            };
            let items = match a.after_block {
                None => &s.study.final_questions,
                Some(_) => &s.study.block_questions,
            };
            for item in items.iter().filter(|i| i.kind == ItemKind::Likert7) {
                if let Some(v) = a.likert.get(&item.id) {
                    values
                        .entry((after.clone(), item.id.clone()))
                        .or_default()
                        .push(*v);
                }
            }
        }
    }
    values
        .into_iter()
        .map(|((after, item), vs)| {
            let xs: Vec<f64> = vs.iter().map(|&v| f64::from(v)).collect();
            let mut sorted = xs.clone();
            sorted.sort_by(f64::total_cmp);
            let median = if sorted.len() % 2 == 1 {
                sorted[sorted.len() / 2]
            } else {
                (sorted[sorted.len() / 2 - 1] + sorted[sorted.len() / 2]) / 2.0
            };
            let mut counts = [0u32; 7];
            for &v in &vs {
                if (1..=7).contains(&v) {
                    counts[usize::from(v - 1)] += 1;
                }
            }
            ItemSummary {
                after,
                item,
                answers: vs.len(),
                mean: mean(&xs),
                se: std_err(&xs),
                median,
                counts,
            }
        })
        .collect()
}

/// Replays every test episode from its seed and executed actions: the recorded
/// observations must come back bit for bit (the simulation is deterministic), which
/// verifies the log; the first `per_condition` of each condition keep their paths.
fn replay_all(
    scene: SceneKind,
    group: &[&Session],
    per_condition: usize,
) -> (Vec<PathSample>, Vec<String>, usize) {
    let mut paths = Vec::new();
    let mut mismatches = Vec::new();
    let mut replayed = 0;
    let mut kept: BTreeMap<Condition, usize> = BTreeMap::new();
    for s in group {
        let mut env = make_env_limited(scene, s.study.max_episode_steps);
        for e in s
            .episodes
            .iter()
            .filter(|e| e.block_kind == BlockKind::Test)
        {
            replayed += 1;
            let position = |v: &SceneView| match v {
                SceneView::Lander(l) => [l.hull.x, l.hull.y],
                SceneView::Quadrotor(q) => [q.pos[0], q.pos[1]],
            };
            let mut first = None;
            let mut path = Vec::with_capacity(e.trajectory.len() + 1);
            let outcome = replay(env.as_mut(), e.seed, &e.trajectory, |env| {
                let view = env.view();
                path.push(position(&view));
                first.get_or_insert(view);
            });
            if outcome != Ok(Some(e.outcome)) {
                mismatches.push(format!(
                    "{} block {} episode {} (seed {})",
                    s.session_id, e.block, e.episode, e.seed
                ));
                continue;
            }
            let first = first.expect("the reset is always seen");
            let k = kept.entry(e.condition).or_default();
            if *k < per_condition {
                *k += 1;
                let (terrain, pad) = match &first {
                    SceneView::Lander(l) => (
                        l.terrain.clone(),
                        [0.5 * (l.pad_x[0] + l.pad_x[1]), l.pad_y],
                    ),
                    SceneView::Quadrotor(q) => (Vec::new(), q.pad),
                };
                paths.push(PathSample {
                    participant: s.participant.clone(),
                    condition: e.condition,
                    seed: e.seed,
                    path,
                    terrain,
                    pad,
                    success: e.success,
                    crash: e.crash,
                });
            }
        }
    }
    (paths, mismatches, replayed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::record::tests::session;
    use crate::study::report::report;

    #[test]
    fn rates_exclude_practice_and_the_anova_pairs_participants() {
        let mut sessions = vec![
            session("P0", 0, 4),
            session("P1", 1, 4),
            session("P2", 2, 4),
        ];
        // Make the assisted condition better for everyone, by different amounts.
        for (i, s) in sessions.iter_mut().enumerate() {
            for e in s
                .episodes
                .iter_mut()
                .filter(|e| e.condition == Condition::PilotCopilot)
            {
                if e.episode <= i as u32 + 1 {
                    e.success = true;
                    e.crash = false;
                }
            }
        }
        let a = &analyze(&sessions, 2)[0];
        assert_eq!(a.participants.len(), 3);
        // Practice is the pilot condition too, but only test blocks count: 4 episodes.
        let r = a
            .rates
            .iter()
            .find(|r| r.participant == "P0" && r.condition == Condition::Pilot)
            .unwrap();
        assert_eq!(r.episodes, 4);
        assert_eq!(r.successes, 2);
        assert_eq!(a.anova_participants, 3);
        // Solo 0.5 for all; assisted 0.75, 0.75, 1.0.
        let f = a.anova_success.unwrap();
        assert_eq!((f.df_effect, f.df_error), (1.0, 2.0));
        let want = rm_anova(&[vec![0.5, 0.75], vec![0.5, 0.75], vec![0.5, 1.0]]).unwrap();
        assert_eq!(f, want);
        assert_eq!(a.binomial.len(), 6);
        assert!(a.binomial.iter().all(|b| b.p0 == 0.5));
    }

    #[test]
    fn duplicates_keep_the_most_complete_copy() {
        let full = session("P0", 0, 2);
        let mut partial = full.clone();
        partial.episodes.truncate(3);
        let (kept, notes) = dedupe(vec![partial, full.clone(), session("P1", 1, 2)]);
        assert_eq!(kept.len(), 2);
        assert_eq!(kept[0].episodes.len(), full.episodes.len());
        assert_eq!(notes.len(), 1);
    }

    #[test]
    fn fabricated_trajectories_are_reported_by_the_replay() {
        // The test sessions' observations are zeros, which no real episode starts from.
        let a = &analyze(&[session("P0", 0, 1)], 1)[0];
        assert_eq!(a.replayed, 3);
        assert_eq!(a.replay_mismatches.len(), 3);
        assert!(report(std::slice::from_ref(a)).contains("did not reproduce"));
    }
}
