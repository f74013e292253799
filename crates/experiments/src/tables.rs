//! The experiments' tables: typed rows computed from runs' records, apart from their
//! Markdown, as the study analysis does it.
//!
//! Contract: each `*_rows` function reads only the results it is given (nothing from disk,
//! no clock) and returns rows that serialise into `summary.json`; each `*_markdown` renders
//! those rows and nothing else. A rate is the mean and standard error over seeds of each
//! run's last `tail` training episodes (all of a solo run's); the best window is the
//! authors' statistic ([`BestWindow`]).

use serde::{Deserialize, Serialize};

pub use super::cell::Cell;
use super::plan::Variant;
use super::{BEST_WINDOW, BEST_WINDOW_HORIZON, BestWindow, Rates, RunResult, RunSpec};
use sa_episode::episode::EpisodeRecord;
use sa_episode::pilots::PilotKind;
use sa_sim::SceneKind;

fn fmt_cell(c: Cell) -> String {
    format!("{:.3} ± {:.3}", c.mean, c.se)
}

/// The rates of each matching run's last `tail` training episodes (all of them when solo).
pub fn rates_where(
    results: &[RunResult],
    tail: usize,
    keep: impl Fn(&RunSpec) -> bool,
) -> Vec<Rates> {
    results
        .iter()
        .filter(|r| keep(&r.spec))
        .map(|r| Rates::of(&r.records[r.records.len().saturating_sub(tail)..]))
        .collect()
}

/// The best window of the matching runs, at the authors' window or `tail` if shorter.
fn best_where(
    results: &[RunResult],
    tail: usize,
    keep: impl Fn(&RunSpec) -> bool,
) -> Option<BestWindow> {
    let runs: Vec<&[EpisodeRecord]> = results
        .iter()
        .filter(|r| keep(&r.spec))
        .map(|r| r.records.as_slice())
        .collect();
    BestWindow::of(&runs, best_window_size(tail), BEST_WINDOW_HORIZON)
}

fn best_window_size(tail: usize) -> usize {
    BEST_WINDOW.min(tail.max(1))
}

/// The paper's Table 1 for the lander (reference section 7), for the side-by-side column.
fn paper_table1(p: PilotKind) -> Option<(&'static str, &'static str)> {
    match p {
        PilotKind::None => Some(("-", "0.026 / 0.156")),
        PilotKind::Sensor => Some(("0.000 / 1.000", "0.060 / 0.650")),
        PilotKind::Laggy => Some(("0.150 / 0.750", "0.287 / 0.186")),
        PilotKind::Noisy => Some(("0.150 / 0.700", "0.240 / 0.160")),
        PilotKind::Optimal => Some(("0.720 / 0.030", "-")),
        _ => None,
    }
}

/// A row of Table 1: one pilot alone (each seed's rates), with its copilot, and where the
/// authors' harness asked it twice a step, alone that way too.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table1Row {
    pub pilot: PilotKind,
    pub alpha: f32,
    /// Asked twice a step, as the authors' assisted runs ask their pilot (a row of its own).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub asked_twice: bool,
    pub solo: Vec<Rates>,
    #[serde(default)]
    pub copilot: Vec<Rates>,
    #[serde(default)]
    pub best_window: Option<BestWindow>,
}

/// Table 1's rows: every pilot of `pilots` and the optimal one.
pub fn table1_rows(results: &[RunResult], pilots: &[PilotKind], tail: usize) -> Vec<Table1Row> {
    let mut rows = Vec::new();
    for p in pilots.iter().copied().chain([PilotKind::Optimal]) {
        let assisted = |s: &RunSpec| s.pilot == p && s.copilot.is_some();
        rows.push(Table1Row {
            pilot: p,
            alpha: p.paper_alpha(),
            asked_twice: false,
            solo: rates_where(results, usize::MAX, |s| {
                s.pilot == p && s.copilot.is_none() && !s.solo_asked_twice
            }),
            copilot: rates_where(results, tail, assisted),
            best_window: best_where(results, tail, assisted),
        });
        let twice = rates_where(results, usize::MAX, |s| {
            s.pilot == p && s.copilot.is_none() && s.solo_asked_twice
        });
        if !twice.is_empty() {
            rows.push(Table1Row {
                pilot: p,
                alpha: p.paper_alpha(),
                asked_twice: true,
                solo: twice,
                copilot: Vec::new(),
                best_window: None,
            });
        }
    }
    rows
}

pub fn table1_markdown(rows: &[Table1Row], scene: SceneKind, tail: usize) -> String {
    let mut md = String::from(
        "| pilot | alpha | solo success | solo crash | +copilot, last 100: success | crash | +copilot, best window: success | crash | episode | paper solo (s / c) | paper +copilot (s / c) |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let f = |v: &[Rates], g: fn(&Rates) -> f64| {
        if v.is_empty() {
            "-".to_string()
        } else {
            fmt_cell(Cell::of_rates(v, g))
        }
    };
    for r in rows {
        let p = r.pilot;
        if r.asked_twice {
            md.push_str(&format!(
                "| {p}, asked twice a step (as assisted) | - | {} | {} | - | - | - | - | - | - | - |\n",
                f(&r.solo, |r| r.success),
                f(&r.solo, |r| r.crash),
            ));
            continue;
        }
        let (ps, pc) = match scene {
            SceneKind::Lander => paper_table1(p).unwrap_or(("-", "-")),
            SceneKind::Quadrotor => ("-", "-"),
        };
        let (bs, bc, be) = match r.best_window {
            Some(b) => (
                fmt_cell(Cell {
                    mean: b.success,
                    se: b.success_se,
                }),
                fmt_cell(Cell {
                    mean: b.crash,
                    se: b.crash_se,
                }),
                b.end.to_string(),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        md.push_str(&format!(
            "| {p} | {} | {} | {} | {} | {} | {bs} | {bc} | {be} | {ps} | {pc} |\n",
            if r.copilot.is_empty() {
                "-".into()
            } else {
                format!("{:.1}", r.alpha)
            },
            f(&r.solo, |r| r.success),
            f(&r.solo, |r| r.crash),
            f(&r.copilot, |r| r.success),
            f(&r.copilot, |r| r.crash),
        ));
    }
    md.push_str(&format!(
        "\nMean ± standard error over seeds. Last 100: each assisted run's last {tail} training episodes. Best window (the authors' statistic): the seeds' returns averaged episode by episode over the first {BEST_WINDOW_HORIZON} episodes, the {}-episode window with the highest mean return, and the rates there; \"episode\" is where it ends. Solo rates over {tail} episodes per seed. The none row with the copilot is the copilot flying alone (alpha 0).\n",
        best_window_size(tail)
    ));
    md
}

/// A cell of Table 2: copilots trained with one pilot, evaluated with another.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table2Row {
    pub trained: PilotKind,
    pub evaluated: PilotKind,
    pub success: Cell,
    pub crash: Cell,
}

pub fn table2_rows(results: &[RunResult], pilots: &[PilotKind]) -> Vec<Table2Row> {
    let mut rows = Vec::new();
    for &trained in pilots {
        for &evaluated in pilots {
            let per_seed: Vec<Rates> = results
                .iter()
                .filter(|r| r.spec.pilot == trained)
                .flat_map(|r| r.evals.iter().filter(|(p, _)| *p == evaluated))
                .map(|(_, recs)| Rates::of(recs))
                .collect();
            rows.push(Table2Row {
                trained,
                evaluated,
                success: Cell::of_rates(&per_seed, |r| r.success),
                crash: Cell::of_rates(&per_seed, |r| r.crash),
            });
        }
    }
    rows
}

pub fn table2_markdown(rows: &[Table2Row], pilots: &[PilotKind]) -> String {
    let mut md = String::from("| trained on \\ evaluated with |");
    for p in pilots {
        md.push_str(&format!(" {p} |"));
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(pilots.len()));
    md.push('\n');
    for &trained in pilots {
        md.push_str(&format!("| {trained} |"));
        for &evaluated in pilots {
            match rows
                .iter()
                .find(|r| r.trained == trained && r.evaluated == evaluated)
            {
                Some(r) => md.push_str(&format!(" {:.2} / {:.2} |", r.success.mean, r.crash.mean)),
                None => md.push_str(" - |"),
            }
        }
        md.push('\n');
    }
    md.push_str("\nSuccess / crash, mean over seeds; each evaluation runs without learning, at the evaluating pilot's alpha.\n");
    md
}

/// One point of a sweep: a group's runs at one alpha.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    pub alpha: f32,
    pub success: Cell,
    pub crash: Cell,
    /// Mean return over the last `tail` episodes, mean over seeds.
    pub reward: f64,
    pub best_window: Option<BestWindow>,
}

/// A row of a sweep: one pilot (or pilot and copilot) at every alpha, and its best alphas.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    pub row: String,
    pub points: Vec<SweepPoint>,
    /// The alpha with the highest mean return at the best window (the authors' rule).
    pub best_alpha_window: Option<f32>,
    /// The alpha with the highest mean return over the last `tail` episodes.
    pub best_alpha_last: Option<f32>,
}

/// A sweep's row: its label and which runs it holds (before the alpha is matched).
pub struct Group<'a> {
    pub label: String,
    pub keep: Box<dyn Fn(&RunSpec) -> bool + 'a>,
}

/// The alpha sweep's groups: one per pilot.
pub fn pilot_groups(pilots: &[PilotKind]) -> Vec<Group<'static>> {
    pilots
        .iter()
        .map(|&p| Group {
            label: p.name().to_string(),
            keep: Box::new(move |s: &RunSpec| s.pilot == p),
        })
        .collect()
}

/// The decoders experiment's groups: one per pilot and copilot variant.
pub fn variant_groups(pilots: &[PilotKind], variants: &[Variant]) -> Vec<Group<'static>> {
    let mut groups = Vec::new();
    for &p in pilots {
        for &v in variants {
            groups.push(Group {
                label: format!("{p}: {}", v.label()),
                keep: Box::new(move |s: &RunSpec| {
                    s.pilot == p && s.copilot.is_some_and(|c| Variant::of(&c) == v)
                }),
            });
        }
    }
    groups
}

pub fn sweep_rows(
    results: &[RunResult],
    groups: &[Group],
    alphas: &[f32],
    tail: usize,
) -> Vec<SweepRow> {
    groups
        .iter()
        .map(|g| {
            let points: Vec<SweepPoint> = alphas
                .iter()
                .map(|&alpha| {
                    let keep =
                        |s: &RunSpec| (g.keep)(s) && s.copilot.is_some_and(|c| c.alpha == alpha);
                    let per_seed = rates_where(results, tail, keep);
                    SweepPoint {
                        alpha,
                        success: Cell::of_rates(&per_seed, |r| r.success),
                        crash: Cell::of_rates(&per_seed, |r| r.crash),
                        reward: Cell::of_rates(&per_seed, |r| r.reward).mean,
                        best_window: best_where(results, tail, keep),
                    }
                })
                .collect();
            let pick = |f: &dyn Fn(&SweepPoint) -> f64| {
                points
                    .iter()
                    .filter(|p| f(p).is_finite())
                    .fold(None::<&SweepPoint>, |best, p| match best {
                        Some(b) if f(b) >= f(p) => Some(b),
                        _ => Some(p),
                    })
                    .map(|p| p.alpha)
            };
            SweepRow {
                row: g.label.clone(),
                best_alpha_window: pick(&|p| p.best_window.map_or(f64::NEG_INFINITY, |b| b.reward)),
                best_alpha_last: pick(&|p| p.reward),
                points,
            }
        })
        .collect()
}

pub fn sweep_markdown(rows: &[SweepRow], what: &str, alphas: &[f32], tail: usize) -> String {
    let mut md = format!("| {what} |");
    for a in alphas {
        md.push_str(&format!(" alpha {a:.1} |"));
    }
    md.push_str(" best alpha (best window) | best alpha (last 100) |\n|---|");
    md.push_str(&"---|".repeat(alphas.len() + 2));
    md.push('\n');
    let alpha = |a: Option<f32>| a.map_or("-".to_string(), |a| format!("{a:.1}"));
    for r in rows {
        md.push_str(&format!("| {} |", r.row));
        for p in &r.points {
            match p.best_window {
                Some(b) => md.push_str(&format!(
                    " {:.3} / {:.3} (best window {:.3} / {:.3}) |",
                    p.success.mean, p.crash.mean, b.success, b.crash
                )),
                None => md.push_str(&format!(" {:.3} / {:.3} |", p.success.mean, p.crash.mean)),
            }
        }
        md.push_str(&format!(
            " {} | {} |\n",
            alpha(r.best_alpha_window),
            alpha(r.best_alpha_last)
        ));
    }
    md.push_str(&format!(
        "\nSuccess / crash over each run's last {tail} training episodes, mean over seeds, and in brackets at the authors' best window. The best alpha is the one with the highest mean return, read at the best window (the authors' rule) or over the last {tail} episodes.\n"
    ));
    md
}

/// A row of the decoders experiment at each copilot's chosen alpha.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChosenRow {
    pub pilot: PilotKind,
    /// The variant's `--variants` name.
    pub copilot: String,
    pub label: String,
    pub alpha: f32,
    pub success: Cell,
    pub crash: Cell,
    pub best_window: Option<BestWindow>,
    pub seeds: usize,
}

pub fn chosen_rows(
    results: &[RunResult],
    pilots: &[PilotKind],
    variants: &[Variant],
    tail: usize,
) -> Vec<ChosenRow> {
    let mut rows = Vec::new();
    for &p in pilots {
        for &v in variants {
            let keep =
                |s: &RunSpec| s.pilot == p && s.copilot.is_some_and(|c| Variant::of(&c) == v);
            let per_seed = rates_where(results, tail, keep);
            rows.push(ChosenRow {
                pilot: p,
                copilot: v.name(),
                label: v.label(),
                alpha: v.chosen_alpha(p),
                success: Cell::of_rates(&per_seed, |r| r.success),
                crash: Cell::of_rates(&per_seed, |r| r.crash),
                best_window: best_where(results, tail, keep),
                seeds: per_seed.len(),
            });
        }
    }
    rows
}

pub fn chosen_markdown(rows: &[ChosenRow], tail: usize) -> String {
    let mut md = format!(
        "| pilot: copilot | alpha | last {tail}: success | crash | best window: success | crash | episode | seeds |\n|---|---|---|---|---|---|---|---|\n"
    );
    for r in rows {
        let (bs, bc, be) = match r.best_window {
            Some(b) => (
                format!("{:.3} ± {:.3}", b.success, b.success_se),
                format!("{:.3} ± {:.3}", b.crash, b.crash_se),
                b.end.to_string(),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        md.push_str(&format!(
            "| {}: {} | {:.1} | {} | {} | {bs} | {bc} | {be} | {} |\n",
            r.pilot,
            r.label,
            r.alpha,
            fmt_cell(r.success),
            fmt_cell(r.crash),
            r.seeds
        ));
    }
    md.push_str(&format!(
        "\nMean ± standard error over seeds; each run's last {tail} of its training episodes; the best window as in Table 1. Alphas from `chosen_alpha` (crates/episode/src/pilots/decoding.rs), chosen on other seeds.\n"
    ));
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CopilotSpec;
    use sa_sim::{Outcome, Preset};

    fn rec(outcome: Outcome, reward: f64) -> EpisodeRecord {
        EpisodeRecord {
            episode: 0,
            seed: 0,
            outcome,
            success: outcome == Outcome::Success,
            crash: outcome.is_crash(),
            steps: 100,
            return_general: reward,
            return_feedback: 0.0,
            return_goal_shaping: 0.0,
            overrides: 0,
            loss: None,
        }
    }

    fn spec(pilot: PilotKind, alpha: Option<f32>, seed: u64) -> RunSpec {
        RunSpec {
            scene: SceneKind::Lander,
            preset: Preset::Paper,
            pilot,
            copilot: alpha.map(CopilotSpec::raw),
            episodes: 4,
            steps: None,
            seed,
            solo_asked_twice: false,
            eval: Vec::new(),
            eval_episodes: 0,
        }
    }

    /// `n_success` successes then crashes, four episodes.
    fn run(spec: RunSpec, outcomes: &[Outcome]) -> RunResult {
        RunResult {
            spec,
            records: outcomes
                .iter()
                .map(|&o| rec(o, if o == Outcome::Success { 100.0 } else { -100.0 }))
                .collect(),
            evals: Vec::new(),
        }
    }

    use Outcome::{Crash, Success};

    #[test]
    fn table1_reads_the_tail_of_assisted_runs_and_all_of_solo_ones() {
        let results = vec![
            // Assisted: crashes early, lands in its last two episodes; two seeds.
            run(
                spec(PilotKind::Laggy, Some(0.8), 0),
                &[Crash, Crash, Success, Success],
            ),
            run(
                spec(PilotKind::Laggy, Some(0.8), 1),
                &[Crash, Crash, Success, Crash],
            ),
            run(
                spec(PilotKind::Laggy, None, 0),
                &[Crash, Success, Crash, Crash],
            ),
            run(spec(PilotKind::Optimal, None, 0), &[Success; 4]),
        ];
        let rows = table1_rows(&results, &[PilotKind::Laggy], 2);
        assert_eq!(rows.len(), 2, "laggy and optimal");
        let laggy = &rows[0];
        let success = Cell::of_rates(&laggy.copilot, |r| r.success);
        assert_eq!(success.mean, 0.75, "last two: 2/2 and 1/2");
        assert_eq!(Cell::of_rates(&laggy.solo, |r| r.success).mean, 0.25);
        let b = laggy.best_window.unwrap();
        // Mean returns by episode over the seeds: -100, -100, 100, 0.
        assert_eq!((b.window, b.end), (2, 4), "episodes 3-4 return the most");
        assert!(rows[1].copilot.is_empty() && rows[1].best_window.is_none());
        let md = table1_markdown(&rows, SceneKind::Lander, 2);
        assert!(
            md.contains("| laggy | 0.8 | 0.250 ± 0.000 | 0.750 ± 0.000 | 0.750 ± 0.250 |"),
            "{md}"
        );
        assert!(md.contains("| optimal | - | 1.000 ± 0.000 |"), "{md}");
        assert!(md.contains("0.287 / 0.186"), "the paper's column: {md}");
    }

    #[test]
    fn table2_reads_each_evaluation_by_the_pilot_that_trained_it() {
        let mut a = run(spec(PilotKind::Laggy, Some(0.8), 0), &[Crash; 2]);
        a.evals = vec![
            (PilotKind::Laggy, vec![rec(Success, 0.0), rec(Crash, 0.0)]),
            (PilotKind::Noisy, vec![rec(Success, 0.0); 2]),
        ];
        let pilots = [PilotKind::Laggy, PilotKind::Noisy];
        let rows = table2_rows(&[a], &pilots);
        let cell = |t, e| {
            rows.iter()
                .find(|r| r.trained == t && r.evaluated == e)
                .unwrap()
        };
        assert_eq!(cell(PilotKind::Laggy, PilotKind::Laggy).success.mean, 0.5);
        assert_eq!(cell(PilotKind::Laggy, PilotKind::Noisy).success.mean, 1.0);
        let md = table2_markdown(&rows, &pilots);
        assert!(md.contains("| laggy | 0.50 / 0.50 | 1.00 / 0.00 |"), "{md}");
    }

    #[test]
    fn a_sweep_picks_the_alpha_with_the_highest_return() {
        let results = vec![
            run(spec(PilotKind::Noisy, Some(0.0), 0), &[Crash, Crash]),
            run(spec(PilotKind::Noisy, Some(0.5), 0), &[Success, Success]),
            run(spec(PilotKind::Noisy, Some(1.0), 0), &[Success, Crash]),
        ];
        let alphas = [0.0, 0.5, 1.0];
        let rows = sweep_rows(&results, &pilot_groups(&[PilotKind::Noisy]), &alphas, 2);
        assert_eq!(rows[0].points.len(), 3);
        assert_eq!(rows[0].best_alpha_last, Some(0.5));
        assert_eq!(rows[0].best_alpha_window, Some(0.5));
        let md = sweep_markdown(&rows, "pilot", &alphas, 2);
        assert!(md.contains("| noisy | 0.000 / 1.000"), "{md}");
        assert!(
            md.trim_end()
                .lines()
                .nth(2)
                .unwrap()
                .ends_with("| 0.5 | 0.5 |"),
            "{md}"
        );
    }

    #[test]
    fn the_chosen_table_has_a_row_per_pilot_and_variant_at_its_alpha() {
        let v = Variant::Raw;
        let alpha = v.chosen_alpha(PilotKind::Laggy);
        let results = vec![run(
            spec(PilotKind::Laggy, Some(alpha), 0),
            &[Success, Crash],
        )];
        let rows = chosen_rows(&results, &[PilotKind::Laggy], &[v], 2);
        assert_eq!(rows[0].seeds, 1);
        assert_eq!(rows[0].success.mean, 0.5);
        let md = chosen_markdown(&rows, 2);
        assert!(
            md.contains(&format!(
                "| laggy: raw action, from scratch | {alpha:.1} | 0.500"
            )),
            "{md}"
        );
    }
}
