//! Running a [`Plan`] into its output folder (native only): `OUT/NAME/runs/` (see
//! [`store`](super::store)), the table as `NAME.md`, its figures, and `summary.json` with
//! the plan's sizes, the typed rows and the wall time. `sa experiment` is this and printing.
//!
//! Contract: a shard runs its slice of the runs and writes no table; the whole experiment
//! reads every slice back (reusing what matches) and then writes everything. Nothing is
//! written outside `OUT/NAME/`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::plan::{Alphas, ExperimentKind, Plan};
use super::store::{Maker, Ran, StoreError, run_all};
use super::tables::{self, ChosenRow, SweepRow, Table1Row, Table2Row};
use super::{RunResult, RunSpec, assistance};
use crate::files::{WriteError, write_atomic};
use sa_sim::{Preset, SceneKind};

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error(transparent)]
    Figure(FigureFailed),
}

/// Where and how to run a plan.
#[derive(Clone, Debug)]
pub struct Output {
    /// The folder the experiment's own folder goes in (`out/experiments`).
    pub out: PathBuf,
    pub threads: usize,
    /// `(i, n)`: run only slice i of n.
    pub shard: Option<(usize, usize)>,
}

/// The typed rows in `summary.json`, one shape per experiment.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum Rows {
    None,
    Table1(Vec<Table1Row>),
    Table2(Vec<Table2Row>),
    Tables {
        table1: Vec<Table1Row>,
        table2: Vec<Table2Row>,
    },
    Sweep(Vec<SweepRow>),
    Chosen(Vec<ChosenRow>),
    Assistance(Vec<assistance::Row>),
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub experiment: ExperimentKind,
    pub scene: SceneKind,
    pub preset: Preset,
    pub seeds: Vec<u64>,
    pub episodes: u32,
    pub steps: Option<u64>,
    pub eval_episodes: u32,
    pub threads: usize,
    pub wall_seconds: f64,
    pub runs: Vec<String>,
    pub rows: Rows,
}

/// What a call did.
pub enum Outcome {
    /// A shard's runs are in `dir/runs`.
    Slice {
        dir: PathBuf,
        runs: usize,
        of: usize,
        reused: usize,
        wall_seconds: f64,
    },
    /// The whole experiment: its folder, the table (empty for the curves) and the summary.
    Done {
        dir: PathBuf,
        markdown: String,
        reused: usize,
        summary: Box<Summary>,
    },
}

/// The rows and Markdown of an experiment's results.
pub fn tabulate(plan: &Plan, results: &[RunResult]) -> (Rows, String) {
    let (pilots, tail) = (&plan.pilots[..], plan.tail());
    let alphas: &[f32] = match &plan.alphas {
        Alphas::List(a) => a,
        Alphas::Chosen => &[],
    };
    match plan.which {
        ExperimentKind::Table1 => {
            let rows = tables::table1_rows(results, pilots, tail);
            let md = tables::table1_markdown(&rows, plan.scene, tail);
            (Rows::Table1(rows), md)
        }
        ExperimentKind::Table2 => {
            let rows = tables::table2_rows(results, pilots);
            let md = tables::table2_markdown(&rows, pilots);
            (Rows::Table2(rows), md)
        }
        ExperimentKind::Tables => {
            let table1 = tables::table1_rows(results, pilots, tail);
            let table2 = tables::table2_rows(results, pilots);
            let md = format!(
                "### Table 1\n\n{}\n### Table 2\n\n{}",
                tables::table1_markdown(&table1, plan.scene, tail),
                tables::table2_markdown(&table2, pilots)
            );
            (Rows::Tables { table1, table2 }, md)
        }
        ExperimentKind::Curves => (Rows::None, String::new()),
        ExperimentKind::AlphaSweep => {
            let rows = tables::sweep_rows(results, &tables::pilot_groups(pilots), alphas, tail);
            let md = tables::sweep_markdown(&rows, "pilot", alphas, tail);
            (Rows::Sweep(rows), md)
        }
        ExperimentKind::Decoders if plan.alphas == Alphas::Chosen => {
            let rows = tables::chosen_rows(results, pilots, &plan.variants, tail);
            let md = tables::chosen_markdown(&rows, tail);
            (Rows::Chosen(rows), md)
        }
        ExperimentKind::Decoders => {
            let groups = tables::variant_groups(pilots, &plan.variants);
            let rows = tables::sweep_rows(results, &groups, alphas, tail);
            let md = tables::sweep_markdown(&rows, "pilot: copilot", alphas, tail);
            (Rows::Sweep(rows), md)
        }
        ExperimentKind::Assistance => {
            let rows = assistance::rows(results, pilots, &plan.rules, tail);
            let md = assistance::markdown(&rows, &plan.rules);
            (Rows::Assistance(rows), md)
        }
    }
}

/// Draws an experiment's figures into its folder: the figures crate's drawer (`sa
/// experiment` passes `sa_figures::experiments::draw`), passed in so that this crate, and the
/// page and Python builds that use it, carry no plotting library.
pub type Drawer<'a> = &'a dyn Fn(&Plan, &[RunResult], &Rows, &Path) -> Result<(), FigureFailed>;

/// A figure that could not be drawn, as its drawer said.
pub type FigureFailed = Box<dyn std::error::Error + Send + Sync>;

/// Runs `plan` (or its slice) and writes its outputs.
pub fn execute(
    plan: &Plan,
    output: &Output,
    made_by: &Maker,
    draw: Drawer,
) -> Result<Outcome, OutputError> {
    let dir = output.out.join(plan.dir_name());
    let start = Instant::now();
    if let Some((i, n)) = output.shard {
        // Slice i of n: every n-th run from the i-th, so long and short runs spread evenly.
        let slice: Vec<RunSpec> = plan.specs.iter().skip(i).step_by(n).cloned().collect();
        let Ran { reused, .. } = run_all(&slice, output.threads, &dir, made_by)?;
        return Ok(Outcome::Slice {
            dir,
            runs: slice.len(),
            of: plan.specs.len(),
            reused,
            wall_seconds: start.elapsed().as_secs_f64(),
        });
    }
    let Ran { results, reused } = run_all(&plan.specs, output.threads, &dir, made_by)?;
    let wall_seconds = start.elapsed().as_secs_f64();
    let (rows, markdown) = tabulate(plan, &results);
    draw(plan, &results, &rows, &dir).map_err(OutputError::Figure)?;
    if !markdown.is_empty() {
        write_atomic(&dir.join(format!("{}.md", plan.which)), markdown.as_bytes())?;
    }
    let summary = Summary {
        experiment: plan.which,
        scene: plan.scene,
        preset: plan.preset,
        seeds: plan.seeds.clone(),
        episodes: plan.episodes,
        steps: plan.steps,
        eval_episodes: plan.eval_episodes,
        threads: output.threads,
        wall_seconds,
        runs: plan.specs.iter().map(RunSpec::name).collect(),
        rows,
    };
    let json = serde_json::to_string_pretty(&summary).expect("the summary serialises");
    write_atomic(&dir.join("summary.json"), json.as_bytes())?;
    Ok(Outcome::Done {
        dir,
        markdown,
        reused,
        summary: Box::new(summary),
    })
}
