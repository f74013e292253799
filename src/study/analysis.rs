//! The analysis of a user study: per-participant rates, the repeated-measures ANOVA with
//! the copilot's presence as the factor, per-participant binomial tests against the solo
//! copilot, questionnaire summaries, and the data behind the paper's user-study figures.
//!
//! Contract: practice episodes never enter the statistics. A participant counts in the
//! ANOVA only if they flew both the solo and the assisted condition; the binomial tests use
//! the solo copilot's success (or crash) rate pooled over every participant's copilot
//! block. Nothing recorded is trusted unchecked: every test episode is replayed through the
//! simulator and counted only if it reproduces its recorded observations and outcome, with
//! success and crash read from the replay; duplicates, episodes outside the plan, actions
//! and answers out of range are named and not counted; participants are keyed by study and
//! id. What was refused is reported, never hidden.

use std::collections::BTreeMap;

use serde::Serialize;

use super::definition::{Condition, ItemKind};
use super::plan::{BlockKind, Plan};
use super::record::{EpisodeLog, Session};
use crate::episode::replay;
use crate::sim::{Outcome, SceneKind, SceneView, make_env_limited};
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
    /// Episodes whose replay did not reproduce the recorded observations or outcome (not
    /// counted).
    pub replay_mismatches: Vec<String>,
    pub replayed: usize,
    /// Records refused or corrected before counting: duplicates, episodes outside the
    /// plan, actions or answers out of range, flags that disagree with the replay.
    pub problems: Vec<String>,
}

/// Several copies of one session (the pieces the receiver merged, a final upload, a
/// download) become one: merged when they agree ([`super::merge`]), else the most complete
/// copy is kept. Says what was done with each.
pub fn dedupe(sessions: Vec<Session>) -> (Vec<Session>, Vec<String>) {
    let mut by_id: BTreeMap<String, Session> = BTreeMap::new();
    let mut notes = Vec::new();
    for s in sessions {
        match by_id.get_mut(&s.session_id) {
            Some(prev) => {
                let size =
                    |s: &Session| (s.episodes.len(), s.answers.len(), s.completed_at.is_some());
                let mut merged = prev.clone();
                match super::merge::merge(&mut merged, s.clone()) {
                    Ok(m) => {
                        notes.push(format!(
                            "{} appears more than once; the copies agree and were merged ({} episodes, {} added by a later copy)",
                            s.session_id,
                            merged.episodes.len(),
                            m.episodes_added
                        ));
                        *prev = merged;
                    }
                    Err(e) => {
                        let keep_new = size(&s) > size(prev);
                        notes.push(format!(
                            "{} appears more than once and the copies disagree ({e}); kept the copy with {} episodes",
                            s.session_id,
                            if keep_new { s.episodes.len() } else { prev.episodes.len() }
                        ));
                        if keep_new {
                            *prev = s;
                        }
                    }
                }
            }
            None => {
                by_id.insert(s.session_id.clone(), s);
            }
        }
    }
    (by_id.into_values().collect(), notes)
}

/// The sessions section of the report: who dropped out (with what they recorded against what
/// their plan asked) and which sessions were pilot runs (`pilot=1`), left out of the analysis.
pub fn sessions_section(sessions: &[Session]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let dropouts: Vec<&Session> = sessions
        .iter()
        .filter(|s| s.completed_at.is_none())
        .collect();
    let pilots: Vec<&Session> = sessions.iter().filter(|s| s.pilot_run).collect();
    let _ = writeln!(
        out,
        "
## Sessions
"
    );
    let _ = writeln!(
        out,
        "{} sessions: {} complete, {} dropped out, {} pilot runs (not analysed).
",
        sessions.len(),
        sessions.len() - dropouts.len(),
        dropouts.len(),
        pilots.len()
    );
    for s in dropouts {
        let plan = super::plan::Plan::new(&s.study, s.participant_number);
        let planned: u32 = plan.blocks.iter().map(|b| b.episodes).sum();
        let _ = writeln!(
            out,
            "- {} dropped out (at {:?}): {} of {} episodes and {} questionnaires recorded (analysed as far as they go)",
            s.session_id,
            s.stage(&plan, !s.study.final_questions.is_empty()),
            s.episodes.len(),
            planned,
            s.answers.len()
        );
    }
    for s in pilots {
        let _ = writeln!(
            out,
            "- {} is a pilot run (pilot=1 in its link): not analysed",
            s.session_id
        );
    }
    out
}

/// Rates over checked episodes, from their replayed outcomes.
fn rates_of(
    participant: &str,
    condition: Condition,
    eps: &[&(&EpisodeLog, Outcome)],
) -> ParticipantRates {
    let steps: u64 = eps.iter().map(|(e, _)| u64::from(e.length)).sum();
    let changes: u64 = eps
        .iter()
        .map(|(e, _)| u64::from(e.trajectory.action_changes()))
        .sum();
    ParticipantRates {
        participant: participant.to_string(),
        condition,
        episodes: eps.len() as u32,
        successes: eps.iter().filter(|(_, o)| *o == Outcome::Success).count() as u32,
        crashes: eps.iter().filter(|(_, o)| o.is_crash()).count() as u32,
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
    // A participant is one session: (study, participant id). Two studies of one scene
    // that both have a `P1` are two participants.
    let participants: Vec<String> = group.iter().map(|s| s.session_id.clone()).collect();
    let checked = check_episodes(scene, group, paths_per_condition);
    let mut rates = Vec::new();
    for (s, eps) in group.iter().zip(&checked.episodes) {
        for c in Condition::ALL {
            let eps: Vec<&(&EpisodeLog, Outcome)> =
                eps.iter().filter(|(e, _)| e.condition == c).collect();
            if !eps.is_empty() {
                rates.push(rates_of(&s.session_id, c, &eps));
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
    let mut problems = checked.problems;
    let questionnaire = summarize_answers(group, &mut problems);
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
        paths: checked.paths,
        replay_mismatches: checked.mismatches,
        replayed: checked.replayed,
        problems,
    }
}

/// Likert answers per questionnaire and item; an answer outside 1..=7 is named in
/// `problems` and not counted.
fn summarize_answers(group: &[&Session], problems: &mut Vec<String>) -> Vec<ItemSummary> {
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
                    if !(1..=7).contains(v) {
                        problems.push(format!(
                            "{} {after} questionnaire, item {}: answer {v} is outside 1..7, not counted",
                            s.session_id, item.id
                        ));
                        continue;
                    }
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

/// What the analysis may count: every test episode of a session that survived the checks,
/// with the outcome its replay produced.
struct Checked<'a> {
    /// Per session of the group: its counted test episodes and their replayed outcomes.
    episodes: Vec<Vec<(&'a EpisodeLog, Outcome)>>,
    paths: Vec<PathSample>,
    mismatches: Vec<String>,
    problems: Vec<String>,
    replayed: usize,
}

/// Checks every test episode before anything counts it, trusting no recorded flag: its
/// (block, episode) must be unique and inside the study's plan, its actions inside the
/// scene's action space, and its replay from the seed and executed actions must reproduce
/// every recorded observation and the recorded outcome bit for bit. Success and crash are
/// then read from the replayed outcome; recorded flags that disagree with it are named. The
/// first `per_condition` episodes of each condition keep their paths for the figure.
fn check_episodes<'a>(
    scene: SceneKind,
    group: &[&'a Session],
    per_condition: usize,
) -> Checked<'a> {
    let n_actions = scene.spec().actions.len();
    let mut checked = Checked {
        episodes: Vec::new(),
        paths: Vec::new(),
        mismatches: Vec::new(),
        problems: Vec::new(),
        replayed: 0,
    };
    let mut kept: BTreeMap<Condition, usize> = BTreeMap::new();
    for s in group {
        let plan = Plan::new(&s.study, s.participant_number);
        let mut env = make_env_limited(scene, s.study.max_episode_steps);
        let mut seen = std::collections::BTreeSet::new();
        let mut counted = Vec::new();
        for e in s
            .episodes
            .iter()
            .filter(|e| e.block_kind == BlockKind::Test)
        {
            let name = format!("{} block {} episode {}", s.session_id, e.block, e.episode);
            let in_plan = plan
                .blocks
                .get(e.block)
                .is_some_and(|b| e.episode < b.episodes);
            if !in_plan {
                checked
                    .problems
                    .push(format!("{name}: not in the study's plan, not counted"));
                continue;
            }
            if !seen.insert((e.block, e.episode)) {
                checked
                    .problems
                    .push(format!("{name}: recorded more than once, counted once"));
                continue;
            }
            if let Some(a) = e
                .trajectory
                .action
                .iter()
                .find(|&&a| usize::from(a) >= n_actions)
            {
                checked.problems.push(format!(
                    "{name}: action {a} is outside the scene's 0..{n_actions}, not counted"
                ));
                continue;
            }
            checked.replayed += 1;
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
            let outcome = match outcome {
                Ok(Some(o)) if o == e.outcome => o,
                _ => {
                    checked.mismatches.push(format!("{name} (seed {})", e.seed));
                    continue;
                }
            };
            let (success, crash) = (outcome == Outcome::Success, outcome.is_crash());
            if (e.success, e.crash) != (success, crash) {
                checked.problems.push(format!(
                    "{name}: the recorded success/crash flags ({}/{}) disagree with the replayed \
                     outcome ({}); counted as replayed",
                    e.success,
                    e.crash,
                    outcome.name()
                ));
            }
            counted.push((e, outcome));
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
                checked.paths.push(PathSample {
                    participant: s.session_id.clone(),
                    condition: e.condition,
                    seed: e.seed,
                    path,
                    terrain,
                    pad,
                    success,
                    crash,
                });
            }
        }
        checked.episodes.push(counted);
    }
    checked
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::StudyDef;
    use crate::study::record::tests::{session, session_with};
    use crate::study::report::report;

    /// Success rate of a session's condition, from the outcomes its episodes really had.
    fn true_success(s: &Session, c: Condition) -> f64 {
        let eps: Vec<_> = s
            .episodes
            .iter()
            .filter(|e| e.block_kind == BlockKind::Test && e.condition == c)
            .collect();
        eps.iter().filter(|e| e.outcome == Outcome::Success).count() as f64 / eps.len() as f64
    }

    #[test]
    fn rates_exclude_practice_and_the_anova_pairs_participants() {
        // The assisted condition lands more often, by different amounts per participant.
        let sessions: Vec<Session> = (0..3u64)
            .map(|i| {
                let mut def =
                    StudyDef::parse(include_str!("../../assets/studies/lander-paper.json"))
                        .unwrap();
                def.practice_episodes = 1;
                def.episodes_per_condition = 4;
                let plan = Plan::new(&def, i);
                session_with(&format!("P{i}"), i, 4, |block, ep| {
                    if plan.blocks[block].condition == Condition::PilotCopilot {
                        ep <= i as u32 + 1
                    } else {
                        ep % 2 == 0
                    }
                })
            })
            .collect();
        let a = &analyze(&sessions, 2)[0];
        assert_eq!(a.participants.len(), 3);
        assert!(
            a.replay_mismatches.is_empty() && a.problems.is_empty(),
            "{:?}",
            a.problems
        );
        // Practice is the pilot condition too, but only test blocks count: 4 episodes.
        let r = a
            .rates
            .iter()
            .find(|r| r.participant == sessions[0].session_id && r.condition == Condition::Pilot)
            .unwrap();
        assert_eq!(r.episodes, 4);
        assert_eq!(r.success(), true_success(&sessions[0], Condition::Pilot));
        assert_eq!(a.anova_participants, 3);
        let want: Vec<Vec<f64>> = sessions
            .iter()
            .map(|s| {
                vec![
                    true_success(s, Condition::Pilot),
                    true_success(s, Condition::PilotCopilot),
                ]
            })
            .collect();
        assert_eq!(a.anova_success, rm_anova(&want));
        assert_eq!(a.binomial.len(), 6);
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
        let mut s = session("P0", 0, 1);
        for e in &mut s.episodes {
            for o in &mut e.trajectory.obs {
                o.fill(0.0);
            }
        }
        let a = &analyze(&[s], 1)[0];
        assert_eq!(a.replayed, 3);
        assert_eq!(a.replay_mismatches.len(), 3);
        assert!(a.rates.is_empty(), "a failed replay is not counted");
        assert!(report(std::slice::from_ref(a)).contains("did not reproduce"));
    }

    /// Rates once counted the stored flags, which nothing checked: a success flag set on a
    /// crash moved the success rate with no mismatch reported.
    #[test]
    fn a_tampered_success_flag_counts_as_replayed_and_is_named() {
        let honest = session("P0", 0, 2);
        let mut tampered = honest.clone();
        let e = tampered
            .episodes
            .iter_mut()
            .find(|e| e.block_kind == BlockKind::Test && e.outcome != Outcome::Success)
            .expect("a test episode that did not land");
        (e.success, e.crash) = (true, false);
        let (a, b) = (&analyze(&[honest], 0)[0], &analyze(&[tampered], 0)[0]);
        let succ = |x: &SceneAnalysis| x.rates.iter().map(|r| r.successes).sum::<u32>();
        assert_eq!(succ(a), succ(b));
        assert_eq!(b.problems.len(), 1);
        assert!(b.problems[0].contains("flags"), "{:?}", b.problems);
        assert!(report(std::slice::from_ref(b)).contains("refused or corrected"));
    }

    /// A record repeated three times once tripled its condition's episodes; an episode index
    /// past the block's end and an action outside the scene counted too.
    #[test]
    fn duplicated_out_of_plan_and_out_of_range_episodes_are_not_counted() {
        let honest = session("P0", 0, 2);
        let mut s = honest.clone();
        let test = s
            .episodes
            .iter()
            .position(|e| e.block_kind == BlockKind::Test)
            .unwrap();
        let dup = s.episodes[test].clone();
        s.episodes.push(dup.clone());
        s.episodes.push(dup.clone());
        let mut late = dup.clone();
        late.episode = 999;
        s.episodes.push(late);
        let mut bad_action = s.episodes[test + 1].clone();
        bad_action.trajectory.action[0] = 200;
        s.episodes[test + 1] = bad_action;
        let (a, b) = (&analyze(&[honest], 0)[0], &analyze(&[s], 0)[0]);
        let eps = |x: &SceneAnalysis| x.rates.iter().map(|r| r.episodes).sum::<u32>();
        assert_eq!(
            eps(b),
            eps(a) - 1,
            "only the honest episodes, less the bad action's"
        );
        let joined = b.problems.join("\n");
        assert_eq!(b.problems.len(), 4, "{joined}");
        assert!(joined.contains("more than once") && joined.contains("not in the study's plan"));
        assert!(joined.contains("action 200"));
    }

    /// A Likert answer of 255 once entered the mean of a 7-point scale.
    #[test]
    fn an_answer_outside_the_scale_is_not_counted() {
        let mut s = session("P0", 0, 1);
        let item = s.study.final_questions[0].id.clone();
        let mut likert = BTreeMap::new();
        likert.insert(item.clone(), 255u8);
        s.answers.push(crate::study::record::Answers {
            after_block: None,
            condition: None,
            at: "t".into(),
            likert,
            text: BTreeMap::new(),
        });
        let a = &analyze(&[s], 0)[0];
        assert!(
            a.questionnaire
                .iter()
                .all(|q| q.item != item || q.answers == 0)
        );
        assert!(
            a.problems.iter().any(|p| p.contains("255")),
            "{:?}",
            a.problems
        );
    }

    /// The ANOVA once paired participants by id alone, merging two studies' `P1`.
    #[test]
    fn participants_of_two_studies_with_one_id_stay_two() {
        let a = session("P1", 1, 2);
        let mut b = session("P1", 1, 2);
        b.study.id = "lander-replication".into();
        b.session_id = Session::id_for(&b.study.id, &b.participant);
        let an = &analyze(&[a, b], 0)[0];
        assert_eq!(an.participants.len(), 2);
        assert_eq!(an.anova_participants, 2);
    }
}
