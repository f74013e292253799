//! `sa experiment ...`: the paper's simulation results, one command each. Arguments and
//! printing only: planning, running, the tables and the figures are
//! `sa_experiments::{plan, store, tables, figures, output}`.

use std::path::PathBuf;

use anyhow::{Context, Result};

use sa_agent::sharing::SharingRule;
use sa_episode::pilots::PilotKind;
use sa_episode::pilots::decoding::DEFAULT_BETA;
use sa_experiments::output::{Outcome, Output, execute};
use sa_experiments::plan::{
    Alphas, ExperimentKind, Plan, Request, Variant, parse_list, parse_shard,
};
use sa_experiments::store::Maker;
use sa_sim::{Preset, SceneKind};

#[derive(clap::Args)]
pub struct ExperimentArgs {
    /// table1, table2, curves, alpha-sweep, tables, decoders or assistance (see README,
    /// "Reproducing the paper").
    which: ExperimentKind,
    #[arg(long, default_value = "lander")]
    scene: SceneKind,
    /// paper or authors (see `crates/sim/src/preset.rs`); the authors' runs are 500,000
    /// environment steps unless --steps says otherwise.
    #[arg(long, default_value = "paper")]
    preset: Preset,
    /// Environment steps per training run (ends with the episode that reaches them;
    /// --episodes still caps the run). Default: the preset's (authors: 500,000).
    #[arg(long)]
    steps: Option<u64>,
    /// Seeds per configuration (the paper: 10).
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// Training episodes per run (default: the paper's 500; a cap of 100,000 when runs are
    /// counted in steps).
    #[arg(long)]
    episodes: Option<u32>,
    /// Episodes for each solo pilot and each evaluation (and the training tail that
    /// Table 1's assisted rates are read from).
    #[arg(long, default_value_t = 100)]
    eval_episodes: u32,
    /// Alphas of the sweep, comma-separated.
    #[arg(long, default_value = "0,0.2,0.4,0.6,0.8,1")]
    alphas: Alphas,
    /// The size the tests use: 2 seeds, 12 episodes, 6 evaluation episodes.
    #[arg(long)]
    quick: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// First seed; run k of a configuration uses seed + k.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, default_value = "out/experiments")]
    out: PathBuf,
    /// Pilots, comma-separated (default: the scene's table; the decoders experiment: laggy
    /// and noisy).
    #[arg(long)]
    pilots: Option<String>,
    /// The Bayesian decoder's rationality (decoders experiment).
    #[arg(long, default_value_t = DEFAULT_BETA)]
    beta: f32,
    /// The decoders experiment's copilots, comma-separated (default all): raw, bayes,
    /// bayes-warm, bayes-frozen, lstm, lstm-warm, lstm-frozen.
    #[arg(long)]
    variants: Option<String>,
    /// `i/n`: run only slice i (0-based) of n of the run list into --out, and print no
    /// table; the same command without --shard then reads every slice back (see
    /// docs/cluster.md).
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// How control is shared: equation3, cascade or intervention (and intervention's
    /// variants intervention-mean, intervention-goal-average, intervention-dominant), or the
    /// diffusion copilot's diffusion and ida (a level in the name: diffusion-0.6). The
    /// assistance experiment compares a comma-separated list (default: equation3, cascade,
    /// intervention, intervention-goal-average, intervention-dominant); the others take one
    /// rule for every assisted run (default: the preset's).
    #[arg(long)]
    sharing: Option<String>,
    /// The level of every diffusion rule in --sharing (diffusion, ida), in [0, 1]; a rule's
    /// name can carry its own instead (diffusion-0.6).
    #[arg(long)]
    gamma: Option<f32>,
}

pub fn experiment(a: ExperimentArgs) -> Result<()> {
    let pilots = a
        .pilots
        .as_deref()
        .map(parse_list::<PilotKind>)
        .transpose()?;
    let variants = a
        .variants
        .as_deref()
        .map(parse_list::<Variant>)
        .transpose()?;
    let mut sharing = a
        .sharing
        .as_deref()
        .map(parse_list::<SharingRule>)
        .transpose()?;
    if let Some(g) = a.gamma {
        let rules = sharing
            .as_mut()
            .filter(|r| r.iter().any(|r| matches!(r, SharingRule::Diffusion(_))))
            .ok_or_else(|| anyhow::anyhow!("--gamma sets the level of a diffusion rule: name one in --sharing (diffusion, ida)"))?;
        for r in rules.iter_mut() {
            if let SharingRule::Diffusion(_) = r {
                *r = r.with_gamma(g).context("--gamma")?;
            }
        }
    }
    let plan = Plan::new(Request {
        which: a.which,
        scene: a.scene,
        preset: a.preset,
        steps: a.steps,
        seeds: a.seeds,
        first_seed: a.seed,
        episodes: a.episodes,
        eval_episodes: a.eval_episodes,
        alphas: a.alphas,
        quick: a.quick,
        pilots,
        beta: a.beta,
        variants,
        sharing,
    })?;
    let threads = a.threads.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    let output = Output {
        out: a.out,
        threads,
        shard: a.shard,
    };
    eprintln!(
        "{} on {} ({} preset): {} runs ({} seeds, {}), {threads} threads -> {}",
        plan.which,
        plan.scene.name(),
        plan.preset,
        plan.specs.len(),
        plan.seeds.len(),
        plan.budget_text(),
        output.out.join(plan.dir_name()).display()
    );
    match execute(
        &plan,
        &output,
        &Maker::here(),
        &sa_figures::experiments::draw,
    )? {
        Outcome::Slice {
            dir,
            runs,
            of,
            reused,
            wall_seconds,
        } => {
            let (i, n) = a.shard.expect("a slice was asked for");
            println!(
                "slice {i}/{n}: {runs} of {of} runs ({reused} reused, {} run) in {wall_seconds:.1} s -> {}",
                runs - reused,
                dir.join("runs").display()
            );
        }
        Outcome::Done {
            dir,
            markdown,
            reused,
            summary,
        } => {
            let runs = dir.join("runs");
            eprintln!(
                "{reused} of {} runs reused from {} (made earlier or by other slices), {} run now",
                summary.runs.len(),
                runs.display(),
                summary.runs.len() - reused
            );
            if !markdown.is_empty() {
                println!("{markdown}");
            }
            println!(
                "wall time {:.1} s for {} runs on {threads} threads; records in {}",
                summary.wall_seconds,
                summary.runs.len(),
                runs.display()
            );
        }
    }
    Ok(())
}
