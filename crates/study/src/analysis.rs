//! The analysis of a user study: per-participant rates, the repeated-measures ANOVA with
//! the copilot's presence as the factor, per-participant binomial tests against the solo
//! copilot, questionnaire summaries, the data behind the paper's user-study figures, and
//! every condition of the study's own design compared (`study::design`).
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
use super::plan::Plan;
use super::problem::{Mismatch, Problem, Questionnaire};
use super::record::{EpisodeLog, Session};
use super::verify::{Blocks, verify_episodes};
use sa_sim::{Outcome, SceneKind, SceneView};
use sa_stats::{Anova, binom_test_two_sided, mean, rm_anova, std_err};

pub use super::rates::ParticipantRates;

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
    /// Mean and standard error over participants of their intervention rates (`None`
    /// without a copilot).
    pub intervention_mean: Option<f64>,
    pub intervention_se: Option<f64>,
}

#[derive(Clone, Debug, Serialize)]
pub struct BinomialRow {
    pub participant: String,
    pub measure: &'static str,
    pub k: u32,
    pub n: u32,
    /// The solo copilot's pooled rate tested against.
    pub p0: f64,
    /// `None` where the test would say nothing (see `no_test`).
    pub p_value: Option<f64>,
    /// Why there is no p-value: a solo rate of 0 or 1 (every other count is "impossible"),
    /// or too few episodes on either side.
    pub no_test: Option<String>,
}

/// Fewer episodes than this, on the copilot's side or the participant's, give no binomial
/// test: a rate from a handful of episodes is no null hypothesis.
pub const MIN_BINOMIAL_EPISODES: u32 = 10;

/// Why a binomial test of `k` of `n` against the copilot alone's `p0` (from `solo_n`
/// episodes) would mean nothing, if it would.
fn binomial_no_test(n: u32, p0: f64, solo_n: u32) -> Option<String> {
    if solo_n < MIN_BINOMIAL_EPISODES {
        Some(format!(
            "the copilot alone flew {solo_n} episodes, fewer than {MIN_BINOMIAL_EPISODES}: its rate is no null hypothesis"
        ))
    } else if n < MIN_BINOMIAL_EPISODES {
        Some(format!("{n} episodes, fewer than {MIN_BINOMIAL_EPISODES}"))
    } else if p0 <= 0.0 || p0 >= 1.0 {
        Some(format!(
            "the copilot alone's rate is {p0:.0}: under it any other count is impossible, so the test is degenerate"
        ))
    } else {
        None
    }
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

/// Episodes, successes and crashes of the copilot flying alone.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct SoloCounts {
    pub episodes: u32,
    pub successes: u32,
    pub crashes: u32,
}

/// Where the solo copilot's rates come from (`watched` or `simulated` in `analysis.json`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SoloSource {
    /// Pooled over the participants' blocks watching it (`copilot`).
    Watched,
    /// The study's starting copilot alone on the assisted block's seeds (the authors'
    /// protocol has no watch block; see `game::solo`).
    Simulated,
}

impl std::fmt::Display for SoloSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SoloSource::Watched => "watched",
            SoloSource::Simulated => "simulated",
        })
    }
}

/// The solo copilot the assisted rates are tested against, and where its rates come from.
#[derive(Clone, Debug, Serialize)]
pub struct SoloCopilot {
    pub source: SoloSource,
    pub counts: SoloCounts,
    /// The paper's Figure 3 point for the scene (success, crash), when it has one.
    pub paper: Option<[f64; 2]>,
}

/// The solo copilot's point in the paper's Figure 3: the lander's is a constant in the
/// authors' human analysis, taken from simulation (success 0.026, crash 0.156); the paper
/// prints none for the quadrotor.
pub fn paper_solo_point(scene: SceneKind) -> Option<[f64; 2]> {
    match scene {
        SceneKind::Lander => Some([0.026, 0.156]),
        SceneKind::Quadrotor => None,
    }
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
    /// What the binomial tests compare with.
    pub solo_copilot: Option<SoloCopilot>,
    pub questionnaire: Vec<ItemSummary>,
    pub paths: Vec<PathSample>,
    /// Episodes whose replay did not reproduce the recorded observations or outcome (not
    /// counted).
    pub replay_mismatches: Vec<Mismatch>,
    pub replayed: usize,
    /// Records refused or corrected before counting: duplicates, episodes outside the
    /// plan, actions or answers out of range, flags that disagree with the replay.
    pub problems: Vec<Problem>,
    /// The paper's Figure 3 beyond the rates (see `study::figure3`).
    pub figure3: super::figure3::Figure3,
    /// Every compared condition together and in pairs, the mixed model, the order and the
    /// questionnaires' comparisons (see `study::design`).
    #[serde(flatten)]
    pub design: super::design::Design,
}

pub use super::sessions::{SLOW, dedupe, sessions_section};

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
        intervention_rate: condition.assisted().then(|| {
            let over: u64 = eps
                .iter()
                .map(|(e, _)| e.trajectory.overrode.iter().filter(|&&o| o).count() as u64)
                .sum();
            over as f64 / steps.max(1) as f64
        }),
    }
}

/// Analyses every study present in `sessions` (deduplicated first by the caller), one
/// analysis per study id: two studies of one scene never share an ANOVA.
/// `paths_per_condition` bounds how many episodes per condition are kept for the figure.
/// A study without a watch block is compared with no solo copilot (see [`analyze_with`]).
pub fn analyze(sessions: &[Session], paths_per_condition: usize) -> Vec<SceneAnalysis> {
    analyze_with(sessions, paths_per_condition, &|_| None)
}

/// [`analyze`], with `simulate` giving the solo copilot's counts for a study whose
/// participants never watched it (`sa analyze` passes `game::solo::simulate`).
pub fn analyze_with(
    sessions: &[Session],
    paths_per_condition: usize,
    simulate: &dyn Fn(&super::StudyDef) -> Option<SoloCounts>,
) -> Vec<SceneAnalysis> {
    let mut studies: Vec<&str> = sessions.iter().map(|s| s.study.id.as_str()).collect();
    studies.sort_unstable();
    studies.dedup();
    studies
        .into_iter()
        .map(|id| {
            let group: Vec<&Session> = sessions.iter().filter(|s| s.study.id == id).collect();
            analyze_study(&group, paths_per_condition, simulate)
        })
        .collect()
}

/// One session per participant: a participant with several sessions (a second browser, or
/// someone else who used their id) is counted with the one whose checks pass for the most
/// test episodes (then the finished one, then the earliest started); the others are named.
fn one_per_participant<'a>(
    group: &[&'a Session],
    checked: Checked<'a>,
) -> (Vec<&'a Session>, Checked<'a>) {
    let mut best: BTreeMap<&str, usize> = BTreeMap::new();
    let rank = |i: usize| {
        (
            checked.episodes[i].len(),
            group[i].completed_at.is_some(),
            std::cmp::Reverse(group[i].started_at.as_str()),
        )
    };
    for (i, s) in group.iter().enumerate() {
        let p = s.participant.as_str();
        match best.get(p) {
            Some(&j) if rank(j) >= rank(i) => {}
            _ => {
                best.insert(p, i);
            }
        }
    }
    let keep: Vec<bool> = (0..group.len())
        .map(|i| best[group[i].participant.as_str()] == i)
        .collect();
    let mut out = Checked {
        episodes: Vec::new(),
        paths: Vec::new(),
        mismatches: checked.mismatches,
        problems: checked.problems,
        replayed: checked.replayed,
    };
    for (i, s) in group.iter().enumerate() {
        if !keep[i] {
            let sessions = group
                .iter()
                .filter(|o| o.participant == s.participant)
                .count();
            out.problems.push(Problem::SecondSession {
                session: s.session_id.clone(),
                sessions,
                started_at: s.started_at.clone(),
                checked: checked.episodes[i].len(),
            });
        }
    }
    let kept: Vec<&Session> = (0..group.len())
        .filter(|&i| keep[i])
        .map(|i| group[i])
        .collect();
    for (i, eps) in checked.episodes.into_iter().enumerate() {
        if keep[i] {
            out.episodes.push(eps);
        }
    }
    out.paths = checked
        .paths
        .into_iter()
        .filter(|(i, _)| keep[*i])
        .collect();
    (kept, out)
}

fn analyze_study(
    all: &[&Session],
    paths_per_condition: usize,
    simulate: &dyn Fn(&super::StudyDef) -> Option<SoloCounts>,
) -> SceneAnalysis {
    let scene = all[0].study.scene;
    let studies = vec![all[0].study.id.clone()];
    let (group, checked) = one_per_participant(all, check_episodes(all, paths_per_condition));
    let group = &group[..];
    // A participant is one session of one study.
    let participants: Vec<String> = group.iter().map(|s| s.session_id.clone()).collect();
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
                intervention_mean: c.assisted().then(|| {
                    mean(
                        &rs.iter()
                            .filter_map(|r| r.intervention_rate)
                            .collect::<Vec<_>>(),
                    )
                }),
                intervention_se: c.assisted().then(|| {
                    std_err(
                        &rs.iter()
                            .filter_map(|r| r.intervention_rate)
                            .collect::<Vec<_>>(),
                    )
                }),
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
    // The solo copilot: pooled over the blocks where participants watched it, else the
    // simulation of the study's starting copilot on the assisted block's seeds.
    let watched: Vec<&ParticipantRates> = rates
        .iter()
        .filter(|r| r.condition == Condition::Copilot)
        .collect();
    let counts = if watched.is_empty() {
        simulate(&all[0].study).map(|c| (SoloSource::Simulated, c))
    } else {
        Some((
            SoloSource::Watched,
            SoloCounts {
                episodes: watched.iter().map(|r| r.episodes).sum(),
                successes: watched.iter().map(|r| r.successes).sum(),
                crashes: watched.iter().map(|r| r.crashes).sum(),
            },
        ))
    };
    let solo_copilot = counts
        .filter(|(_, c)| c.episodes > 0)
        .map(|(source, counts)| SoloCopilot {
            source,
            counts,
            paper: paper_solo_point(scene),
        });
    let mut binomial = Vec::new();
    if let Some(solo) = &solo_copilot {
        let n = f64::from(solo.counts.episodes);
        let p_success = f64::from(solo.counts.successes) / n;
        let p_crash = f64::from(solo.counts.crashes) / n;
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
                    p_value: binomial_no_test(r.episodes, p0, solo.counts.episodes)
                        .is_none()
                        .then(|| binom_test_two_sided(u64::from(k), u64::from(r.episodes), p0)),
                    no_test: binomial_no_test(r.episodes, p0, solo.counts.episodes),
                });
            }
        }
    }
    let mut problems = checked.problems;
    let (questionnaire, likert) = summarize_answers(group, &mut problems);
    let design = super::design::analyze(&all[0].study, group, &checked.episodes, &rates, &likert);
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
        solo_copilot,
        questionnaire,
        paths: checked.paths.into_iter().map(|(_, p)| p).collect(),
        replay_mismatches: checked.mismatches,
        replayed: checked.replayed,
        problems,
        figure3: super::figure3::figure3(group),
        design,
    }
}

/// Likert answers per questionnaire and item, and each block answer with its participant
/// for the comparisons; an answer outside 1..=7 is named in `problems` and not counted.
fn summarize_answers(
    group: &[&Session],
    problems: &mut Vec<Problem>,
) -> (Vec<ItemSummary>, Vec<super::design::Likert>) {
    let mut values: BTreeMap<(String, String), Vec<u8>> = BTreeMap::new();
    let mut likert = Vec::new();
    for s in group {
        let plan = Plan::new(&s.study, s.participant_number);
        let mut answered = std::collections::BTreeSet::new();
        for a in &s.answers {
            let asked = match a.after_block {
                None => !s.study.final_questions.is_empty(),
                Some(b) => plan.blocks.get(b).is_some_and(|b| b.questionnaire),
            };
            let which = a
                .after_block
                .map_or(Questionnaire::Final, Questionnaire::AfterBlock);
            if !asked {
                problems.push(Problem::UnaskedAnswers {
                    session: s.session_id.clone(),
                    which,
                });
                continue;
            }
            if !answered.insert(a.after_block) {
                problems.push(Problem::AnsweredTwice {
                    session: s.session_id.clone(),
                    which,
                });
                continue;
            }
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
                        problems.push(Problem::LikertOutOfRange {
                            session: s.session_id.clone(),
                            after: after.clone(),
                            item: item.id.clone(),
                            value: *v,
                        });
                        continue;
                    }
                    values
                        .entry((after.clone(), item.id.clone()))
                        .or_default()
                        .push(*v);
                    if let (Some(_), Some(c)) = (a.after_block, a.condition) {
                        likert.push((s.session_id.clone(), c, item.id.clone(), *v));
                    }
                }
            }
        }
    }
    let summaries = values
        .into_iter()
        .map(|((after, item), vs)| {
            let xs: Vec<f64> = vs.iter().map(|&v| f64::from(v)).collect();
            let median = sa_stats::median(&xs);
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
        .collect();
    (summaries, likert)
}

/// What the analysis may count: every test episode of a session that survived the checks,
/// with the outcome its replay produced.
struct Checked<'a> {
    /// Per session of the group: its counted test episodes and their replayed outcomes.
    episodes: Vec<Vec<(&'a EpisodeLog, Outcome)>>,
    /// Figure paths, with the index in the group of the session each came from.
    paths: Vec<(usize, PathSample)>,
    mismatches: Vec<Mismatch>,
    problems: Vec<Problem>,
    replayed: usize,
}

/// Every test episode through [`verify_episodes`] (the receiver's completion check runs the
/// same); the first `per_condition` counted episodes of each condition keep their paths for
/// the figure.
fn check_episodes<'a>(group: &[&'a Session], per_condition: usize) -> Checked<'a> {
    let mut checked = Checked {
        episodes: Vec::new(),
        paths: Vec::new(),
        mismatches: Vec::new(),
        problems: Vec::new(),
        replayed: 0,
    };
    let mut kept: BTreeMap<Condition, usize> = BTreeMap::new();
    for (i, s) in group.iter().enumerate() {
        let v = verify_episodes(s, Blocks::Test, per_condition > 0);
        checked.problems.extend(v.problems);
        checked.mismatches.extend(v.mismatches);
        checked.replayed += v.replayed;
        let mut counted = Vec::new();
        for c in v.counted {
            let e = c.episode;
            let k = kept.entry(e.condition).or_default();
            if let (true, Some(first)) = (*k < per_condition, &c.first) {
                *k += 1;
                let (terrain, pad) = match first {
                    SceneView::Lander(l) => (
                        l.terrain.clone(),
                        [0.5 * (l.pad_x[0] + l.pad_x[1]), l.pad_y],
                    ),
                    SceneView::Quadrotor(q) => (Vec::new(), q.pad),
                };
                checked.paths.push((
                    i,
                    PathSample {
                        participant: s.session_id.clone(),
                        condition: e.condition,
                        seed: e.seed,
                        path: c.path,
                        terrain,
                        pad,
                        success: c.outcome == Outcome::Success,
                        crash: c.outcome.is_crash(),
                    },
                ));
            }
            counted.push((e, c.outcome));
        }
        checked.episodes.push(counted);
    }
    checked
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StudyDef;
    use crate::fixtures::{session, session_with};
    use crate::plan::BlockKind;
    use crate::report::report;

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
                    StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json"))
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
        // The shipped study has no watch block: the solo copilot comes from simulation.
        let solo = SoloCounts {
            episodes: 30,
            successes: 3,
            crashes: 6,
        };
        let a = &analyze_with(&sessions, 2, &|_| Some(solo))[0];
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
        let s = a.solo_copilot.as_ref().unwrap();
        assert_eq!((s.source, s.counts), (SoloSource::Simulated, solo));
        assert_eq!(a.binomial[0].p0, 0.1);
        // Four episodes a block: no test, and the report says why.
        assert_eq!(a.binomial[0].p_value, None);
        let why = a.binomial[0].no_test.as_deref().unwrap();
        assert!(why.contains("4 episodes, fewer than 10"), "{why}");
        let text = report(std::slice::from_ref(a));
        assert!(text.contains("The copilot alone (simulated)"));
        assert!(text.contains(&format!("no test: {why}")));
    }

    /// With a watch block, the solo copilot is the participants' watched one, pooled.
    #[test]
    fn a_watch_block_gives_the_solo_copilot_when_there_is_one() {
        let mut def =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        (def.practice_episodes, def.episodes_per_condition) = (1, 2);
        // The paper's text's three conditions.
        def.conditions = Condition::ALL[..3].to_vec();
        let s = crate::fixtures::session_with_def(def, "P0", 0);
        assert_eq!(s.episodes.len(), 1 + 3 * 2);
        let a = &analyze_with(&[s], 0, &|_| panic!("not simulated with a watch block"))[0];
        let solo = a.solo_copilot.as_ref().expect("watched");
        assert_eq!(
            (solo.source, solo.counts.episodes),
            (SoloSource::Watched, 2)
        );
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
        assert_eq!(a.replayed, 2);
        assert_eq!(a.replay_mismatches.len(), 2);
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
        assert!(
            matches!(b.problems[0], Problem::FlagsDisagree { .. }),
            "{:?}",
            b.problems
        );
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
        assert_eq!(b.problems.len(), 4, "{:?}", b.problems);
        let has = |f: fn(&Problem) -> bool| b.problems.iter().any(f);
        assert!(has(|p| matches!(p, Problem::RecordedTwice(_))));
        assert!(has(|p| matches!(p, Problem::NotInPlan(_))));
        assert!(has(|p| matches!(
            p,
            Problem::ActionOutOfRange { action: 200, .. }
        )));
    }

    /// A Likert answer of 255 once entered the mean of a 7-point scale.
    #[test]
    fn an_answer_outside_the_scale_is_not_counted() {
        let mut s = session("P0", 0, 1);
        let item = s.study.final_questions[0].id.clone();
        let mut likert = BTreeMap::new();
        likert.insert(item.clone(), 255u8);
        s.answers.push(crate::record::Answers {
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
            a.problems
                .iter()
                .any(|p| matches!(p, Problem::LikertOutOfRange { value: 255, .. })),
            "{:?}",
            a.problems
        );
    }

    /// The ANOVA once paired participants by id alone, merging two studies' `P1`; then it
    /// grouped studies by scene, so two studies of the lander went into one ANOVA.
    #[test]
    fn two_studies_of_one_scene_are_analysed_apart() {
        let a = session("P1", 1, 2);
        let mut b = session("P1", 1, 2);
        b.study.id = "lander-replication".into();
        b.session_id = Session::id_for(&b.study.id, &b.participant);
        let c = session("P2", 2, 2);
        let an = analyze(&[a, b, c], 0);
        assert_eq!(an.len(), 2);
        let by = |id: &str| an.iter().find(|x| x.studies == [id]).unwrap();
        assert_eq!(by("lander-paper").participants.len(), 2);
        assert_eq!(by("lander-paper").anova_participants, 2);
        assert_eq!(by("lander-replication").participants.len(), 1);
    }

    /// A forged session with a real participant's id and 40 episodes that do not replay
    /// once pushed the real session out (the larger copy was kept). Copies are keyed by the
    /// session's token; of two sessions of one participant the one whose episodes check out
    /// counts, and the other is named.
    #[test]
    fn a_forged_second_session_of_a_participant_does_not_replace_theirs() {
        let mut real = session("P7", 7, 2);
        real.token = Some("1".repeat(32));
        let mut forged = real.clone();
        forged.token = Some("2".repeat(32));
        let extra = forged.episodes.clone();
        forged.episodes.extend(extra.clone());
        forged.episodes.extend(extra);
        for e in &mut forged.episodes {
            for o in &mut e.trajectory.obs {
                o.fill(0.5);
            }
        }
        let (kept, _) = dedupe(vec![real.clone(), forged]);
        assert_eq!(kept.len(), 2, "two tokens are two sessions");
        let a = &analyze(&kept, 0)[0];
        let honest = &analyze(std::slice::from_ref(&real), 0)[0];
        assert_eq!(a.participants.len(), 1);
        let eps = |x: &SceneAnalysis| x.rates.iter().map(|r| r.episodes).sum::<u32>();
        assert_eq!(eps(a), eps(honest));
        assert!(
            a.problems
                .iter()
                .any(|p| matches!(p, Problem::SecondSession { sessions: 2, .. })),
            "{:?}",
            a.problems
        );
    }

    /// 200 copies of the final questionnaire once moved `prefer_assisted` from 4.00 (n = 4)
    /// to 6.94 (n = 204).
    #[test]
    fn a_questionnaire_answered_many_times_counts_once() {
        let mut s = session("P0", 0, 1);
        let item = s.study.final_questions[0].id.clone();
        let answers = |v: u8| crate::record::Answers {
            after_block: None,
            condition: None,
            at: "t".into(),
            likert: [(item.clone(), v)].into_iter().collect(),
            text: BTreeMap::new(),
        };
        s.answers.push(answers(4));
        for _ in 0..200 {
            s.answers.push(answers(7));
        }
        let a = &analyze(&[s], 0)[0];
        let q = a.questionnaire.iter().find(|q| q.item == item).unwrap();
        assert_eq!((q.answers, q.mean), (1, 4.0));
        assert!(
            a.problems
                .iter()
                .any(|p| matches!(p, Problem::AnsweredTwice { .. }))
        );
    }

    /// Time was not kept: a 1,000-tick episode once took 21.2 s at a 29.9 Hz display and
    /// nothing recorded it. Each episode records its real-time factor; a session below
    /// 0.95 on average is named.
    #[test]
    fn a_session_that_ran_slower_than_real_time_is_named() {
        let fast = session("P0", 0, 1);
        let mut slow = session("P1", 1, 1);
        for e in &mut slow.episodes {
            for t in &mut e.trajectory.t_ms {
                *t *= 1.1;
            }
            e.realtime = crate::record::realtime_factor(&e.trajectory, 50);
        }
        assert!(
            fast.episodes
                .iter()
                .all(|e| e.realtime.is_none() || e.realtime == Some(1.0))
        );
        let text = sessions_section(&[fast, slow]);
        assert!(text.contains("P1 ran at 0.909"), "{text}");
        assert!(!text.contains("P0 ran at"), "{text}");
    }

    /// A participant id with a newline once added a forged "F(1, 99) = 123.456" line to
    /// the report.
    #[test]
    fn ids_in_the_report_cannot_forge_lines_or_cells() {
        let mut s = session("P0\n- success rate: F(1, 99) = 123.456 | x", 0, 1);
        for e in &mut s.episodes {
            e.participant = s.participant.clone();
        }
        let a = analyze(&[s], 0);
        let r = report(&a);
        assert!(
            !r.lines().any(|l| l.starts_with("- success rate: F(1, 99)")),
            "{r}"
        );
        assert!(r.contains("P0\\n"), "{r}");
        assert!(!r.contains("123.456 | x"), "{r}");
    }
}
