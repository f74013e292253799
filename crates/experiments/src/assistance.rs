//! The assistance comparison (`sa experiment assistance`): every simulated pilot alone, with
//! the paper's equation 3 at that pilot's alpha, with the authors' cascade at the same alpha,
//! and with intervention assistance (no alpha), on the same seeds.
//!
//! Contract: [`plan`] spells out every run; [`rows`] computes the typed table from the runs'
//! records (nothing else), apart from its Markdown ([`markdown`]). Every figure is the last
//! `tail` episodes of a run of `episodes`: the pilot alone flies the same episode seeds as the
//! assisted runs' tail, so "never worse than the pilot alone" compares the same episodes (a
//! solo baseline over other seeds once marked an intervention that never intervened as worse).
//! Every learning run uses the same NFQI loop and stores the executed action. Intervention's rate is IDA's autonomy measure: the share of steps where
//! the copilot's action replaced the pilot's.

use serde::{Deserialize, Serialize};

pub use super::cell::Cell;
use super::{CopilotSpec, Rates, RunResult, RunSpec};
use sa_agent::intervention::Proposal;
use sa_agent::sharing::SharingRule;
use sa_episode::episode::EpisodeRecord;
use sa_episode::pilots::PilotKind;
use sa_sim::{Preset, SceneKind};

/// The pilots of the comparison for a scene: the scene's Table 1 pilots, the optimal pilot
/// and the keyboard participant model.
pub fn pilots(scene: SceneKind) -> Vec<PilotKind> {
    let mut p = PilotKind::table(scene).to_vec();
    p.extend([PilotKind::Optimal, PilotKind::Keyboard]);
    p
}

/// The rules compared by default: equation 3, the cascade, and intervention with the
/// copilot's proposal, the goal-average proposal and the dominant proposal.
pub fn default_rules() -> Vec<SharingRule> {
    [
        "equation3",
        "cascade",
        "intervention",
        "intervention-goal-average",
        "intervention-dominant",
    ]
    .iter()
    .map(|r| r.parse().expect("a rule's own name"))
    .collect()
}

/// The copilot of one assisted condition. Equation 3 and the cascade share at the pilot's
/// alpha; an alpha of 1 (the optimal pilot's) leaves the pilot alone, so those are not run.
/// Intervention's copilot learns when it proposes; a proposal from the judge alone has
/// nothing to train, and neither has the diffusion copilot (trained beforehand on
/// demonstrations).
fn copilot_for(pilot: PilotKind, rule: SharingRule) -> Option<CopilotSpec> {
    let spec = CopilotSpec::raw(pilot.paper_alpha()).shared_by(rule);
    match rule {
        SharingRule::Diffusion(_) => Some(CopilotSpec {
            learn: false,
            ..spec
        }),
        SharingRule::Intervention(i) => Some(CopilotSpec {
            learn: i.proposal == Proposal::Copilot,
            ..spec
        }),
        _ if pilot.paper_alpha() >= 1.0 => None,
        _ => Some(spec),
    }
}

/// Every run: per seed and pilot, the pilot alone and each rule's assisted run, all of
/// `episodes` episodes (their last `tail` are the table's). Longest first.
pub fn plan(
    scene: SceneKind,
    preset: Preset,
    pilots: &[PilotKind],
    rules: &[SharingRule],
    seeds: &[u64],
    episodes: u32,
) -> Vec<RunSpec> {
    let mut specs = Vec::new();
    for &seed in seeds {
        for &pilot in pilots {
            let base = RunSpec {
                scene,
                preset,
                pilot,
                copilot: None,
                episodes,
                steps: None,
                seed,
                solo_asked_twice: false,
                eval: Vec::new(),
                eval_episodes: 0,
            };
            for &rule in rules {
                if let Some(c) = copilot_for(pilot, rule) {
                    specs.push(RunSpec {
                        copilot: Some(c),
                        ..base.clone()
                    });
                }
            }
            specs.push(base);
        }
    }
    specs.sort_by_key(|s| std::cmp::Reverse(s.copilot.is_some_and(|c| c.learn)));
    specs
}

/// One condition's figures for one pilot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Figures {
    /// `solo`, or the rule's name.
    pub condition: String,
    pub success: Cell,
    pub crash: Cell,
    /// Intervention only: the share of steps where the copilot's action ran instead.
    pub intervention_rate: Option<Cell>,
    /// Intervention only: success at least the solo pilot's and crash at most it, each
    /// within one standard error of the difference.
    pub never_worse: Option<bool>,
    pub seeds: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub pilot: PilotKind,
    /// The alpha equation 3 and the cascade shared at.
    pub alpha: f32,
    pub figures: Vec<Figures>,
}

fn condition_of(spec: &RunSpec) -> String {
    match spec.copilot {
        None => "solo".into(),
        Some(c) => c.plan.sharing.map_or("equation3".into(), |r| r.name()),
    }
}

/// The table, one row per pilot, its conditions in the order `rules` gives them after solo.
pub fn rows(
    results: &[RunResult],
    pilots: &[PilotKind],
    rules: &[SharingRule],
    tail: usize,
) -> Vec<Row> {
    let conditions: Vec<String> = std::iter::once("solo".to_string())
        .chain(rules.iter().map(|r| r.name()))
        .collect();
    pilots
        .iter()
        .map(|&pilot| {
            let mut figures: Vec<Figures> = conditions
                .iter()
                .filter_map(|cond| {
                    let runs: Vec<&RunResult> = results
                        .iter()
                        .filter(|r| r.spec.pilot == pilot && &condition_of(&r.spec) == cond)
                        .collect();
                    if runs.is_empty() {
                        return None;
                    }
                    let per = |f: &dyn Fn(&[EpisodeRecord]) -> f64| {
                        runs.iter()
                            .map(|r| f(&r.records[r.records.len().saturating_sub(tail)..]))
                            .collect::<Vec<f64>>()
                    };
                    let success = Cell::of(&per(&|r| Rates::of(r).success));
                    let crash = Cell::of(&per(&|r| Rates::of(r).crash));
                    let intervenes = runs[0]
                        .spec
                        .copilot
                        .and_then(|c| c.plan.sharing)
                        .is_some_and(|r| !r.takes_alpha());
                    let intervention_rate =
                        intervenes.then(|| Cell::of(&per(&super::intervention_rate)));
                    Some(Figures {
                        condition: cond.clone(),
                        success,
                        crash,
                        intervention_rate,
                        never_worse: None,
                        seeds: runs.len(),
                    })
                })
                .collect();
            if let Some(solo) = figures.iter().find(|f| f.condition == "solo").cloned() {
                for f in figures.iter_mut().filter(|f| f.intervention_rate.is_some()) {
                    let se = |a: Cell, b: Cell| (a.se * a.se + b.se * b.se).sqrt();
                    f.never_worse = Some(
                        f.success.mean >= solo.success.mean - se(f.success, solo.success)
                            && f.crash.mean <= solo.crash.mean + se(f.crash, solo.crash),
                    );
                }
            }
            Row {
                pilot,
                alpha: pilot.paper_alpha(),
                figures,
            }
        })
        .collect()
}

/// The table in Markdown: one row per pilot, success / crash per condition (and
/// intervention's rate), with a legend.
pub fn markdown(rows: &[Row], rules: &[SharingRule]) -> String {
    let mut md = String::from("| pilot | alpha | solo |");
    for r in rules {
        md.push_str(&format!(" {r} |"));
    }
    md.push_str("\n|---|---|---|");
    for _ in rules {
        md.push_str("---|");
    }
    md.push('\n');
    for row in rows {
        md.push_str(&format!("| {} | {:.1} |", row.pilot, row.alpha));
        let cond = std::iter::once("solo".to_string()).chain(rules.iter().map(|r| r.name()));
        for c in cond {
            match row.figures.iter().find(|f| f.condition == c) {
                None => md.push_str(" - |"),
                Some(f) => {
                    md.push_str(&format!(
                        " {:.3} ± {:.3} / {:.3} ± {:.3}",
                        f.success.mean, f.success.se, f.crash.mean, f.crash.se
                    ));
                    if let Some(rate) = f.intervention_rate {
                        md.push_str(&format!(", rate {:.3}", rate.mean));
                    }
                    if f.never_worse == Some(false) {
                        md.push_str(" (worse than solo)");
                    }
                    md.push_str(" |");
                }
            }
        }
        md.push('\n');
    }
    md.push_str(
        "\nSuccess / crash, mean ± standard error over seeds, over the last episodes of each run (the same episode seeds for the pilot alone and every rule); assisted runs learn throughout. Equation 3 and the cascade share at the pilot's alpha (not run where alpha is 1: the pilot alone). Intervention takes no alpha, and is judged by the preset's shipped optimal pilot's network over the scene's goal candidates; its rate is the share of steps where the copilot's action replaced the pilot's. \"Worse than solo\": success below, or crash above, the pilot's alone by more than one standard error of the difference.\n",
    );
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::Outcome;

    fn rec(outcome: Outcome, steps: u32, overrides: u32) -> EpisodeRecord {
        EpisodeRecord {
            episode: 0,
            seed: 0,
            outcome,
            success: outcome == Outcome::Success,
            crash: outcome.is_crash(),
            steps,
            return_general: 0.0,
            return_feedback: 0.0,
            return_goal_shaping: 0.0,
            overrides,
            loss: None,
        }
    }

    fn result(spec: RunSpec, records: Vec<EpisodeRecord>) -> RunResult {
        RunResult {
            spec,
            records,
            evals: Vec::new(),
        }
    }

    #[test]
    fn the_plan_runs_every_rule_once_per_pilot_and_seed_and_skips_alpha_one() {
        let rules = default_rules();
        let pilots = [PilotKind::Laggy, PilotKind::Optimal];
        let specs = plan(
            SceneKind::Lander,
            Preset::Paper,
            &pilots,
            &rules,
            &[0, 1],
            500,
        );
        // Laggy: solo + 5 rules; optimal: solo + the 3 intervention rules.
        assert_eq!(specs.len(), 2 * (6 + 4));
        assert!(
            specs.iter().all(|s| s.episodes == 500),
            "solo flies the same episodes"
        );
        let names: std::collections::HashSet<String> = specs.iter().map(RunSpec::name).collect();
        assert_eq!(names.len(), specs.len(), "every run has its own name");
        assert!(names.contains("laggy-copilot-a0.80-seed0"));
        assert!(names.contains("laggy-copilot-a0.80-cascade-seed0"));
        assert!(names.contains("laggy-copilot-intervention-seed1"));
        assert!(names.contains("optimal-copilot-intervention-goal-average-frozen-seed0"));
        assert!(!names.iter().any(|n| n.starts_with("optimal-copilot-a")));
        // Learning runs come first.
        let first_frozen = specs
            .iter()
            .position(|s| !s.copilot.is_some_and(|c| c.learn));
        assert!(
            specs[first_frozen.unwrap()..]
                .iter()
                .all(|s| !s.copilot.is_some_and(|c| c.learn))
        );
    }

    #[test]
    fn the_table_reads_rates_from_the_last_episodes_and_judges_never_worse() {
        let rules: Vec<SharingRule> = ["intervention-goal-average"]
            .iter()
            .map(|r| r.parse().unwrap())
            .collect();
        let specs = plan(
            SceneKind::Lander,
            Preset::Paper,
            &[PilotKind::Noisy],
            &rules,
            &[0, 1],
            4,
        );
        let mut results = Vec::new();
        for s in specs {
            let recs = match (s.copilot.is_some(), s.seed) {
                // Solo: half succeed, half crash, on each seed.
                (false, _) => vec![rec(Outcome::Success, 10, 0), rec(Outcome::Crash, 10, 0)],
                // Assisted: two early crashes, then the last two episodes both succeed on
                // seed 0 and one succeeds on seed 1; 5 of 20 steps overridden.
                (true, 0) => vec![
                    rec(Outcome::Crash, 10, 0),
                    rec(Outcome::Crash, 10, 0),
                    rec(Outcome::Success, 10, 2),
                    rec(Outcome::Success, 10, 3),
                ],
                (true, _) => vec![
                    rec(Outcome::Crash, 10, 0),
                    rec(Outcome::Crash, 10, 0),
                    rec(Outcome::Success, 10, 5),
                    rec(Outcome::Timeout, 10, 0),
                ],
            };
            results.push(result(s, recs));
        }
        let rows = rows(&results, &[PilotKind::Noisy], &rules, 2);
        let f = &rows[0].figures;
        assert_eq!(f[0].condition, "solo");
        assert_eq!(f[0].success.mean, 0.5);
        assert_eq!(f[0].crash.mean, 0.5);
        assert_eq!(f[1].condition, "intervention-goal-average");
        assert_eq!(f[1].success.mean, 0.75);
        assert_eq!(f[1].crash.mean, 0.0);
        assert_eq!(f[1].intervention_rate.unwrap().mean, 0.25);
        assert_eq!(f[1].never_worse, Some(true));
        assert_eq!(f[0].never_worse, None);
        let md = markdown(&rows, &rules);
        assert!(md.contains("| noisy | 0.5 | 0.500 ± 0.000 / 0.500 ± 0.000 |"));
        assert!(md.contains("0.750 ± 0.250 / 0.000 ± 0.000, rate 0.250 |"));
    }

    #[test]
    fn an_intervention_that_crashes_more_is_marked_worse() {
        let rules: Vec<SharingRule> = vec!["intervention".parse().unwrap()];
        let specs = plan(
            SceneKind::Lander,
            Preset::Paper,
            &[PilotKind::Optimal],
            &rules,
            &[0],
            2,
        );
        let results: Vec<RunResult> = specs
            .into_iter()
            .map(|s| {
                let o = if s.copilot.is_some() {
                    Outcome::Crash
                } else {
                    Outcome::Success
                };
                result(s, vec![rec(o, 5, 1), rec(o, 5, 1)])
            })
            .collect();
        let rows = rows(&results, &[PilotKind::Optimal], &rules, 2);
        assert_eq!(rows[0].figures[1].never_worse, Some(false));
        assert!(markdown(&rows, &rules).contains("(worse than solo)"));
    }
}
