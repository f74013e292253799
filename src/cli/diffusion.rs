//! `sa train-diffusion`: arguments and dispatch for training the diffusion copilot.

use anyhow::{Result, bail};

use sa_agent::diffusion::{DiffusionConfig, TrainConfig, save};
use sa_experiments::diffusion::{DiffusionTraining, train_diffusion};
use sa_experiments::files::write_weights;
use sa_sim::{Preset, SceneKind};

#[derive(clap::Args)]
pub struct DiffusionArgs {
    #[arg(long, default_value = "lander")]
    scene: SceneKind,
    /// paper or authors: the engines and rules the demonstrations are flown under, and whose
    /// optimal pilot flies them.
    #[arg(long, default_value = "paper")]
    preset: Preset,
    /// Demonstration episodes of the optimal pilot (the landed ones are kept).
    #[arg(long, default_value_t = 1000)]
    episodes: u32,
    /// Seeds the demonstration episodes.
    #[arg(long, default_value_t = 1)]
    demo_seed: u64,
    /// Minibatch updates.
    #[arg(long, default_value_t = 40_000)]
    updates: u64,
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// Adam's learning rate at the start (it falls linearly to a tenth).
    #[arg(long, default_value_t = 1e-3)]
    lr: f32,
    /// Steps of the noise schedule (the released code: 50).
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// Hidden layer widths of the noise network, comma-separated.
    #[arg(long, default_value = "256,256")]
    hidden: String,
    /// Seeds the weights, the minibatches, the noise and the model's sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Save as PATH.safetensors (the record embedded) and PATH.json (the shipped ones are
    /// assets/diffusion/SCENE and assets/diffusion/lander-authors).
    #[arg(long)]
    save: std::path::PathBuf,
}

pub fn train(a: DiffusionArgs) -> Result<()> {
    let hidden: Vec<usize> = a
        .hidden
        .split(',')
        .map(|w| w.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("--hidden '{}': {e}", a.hidden))?;
    if hidden.is_empty() || hidden.len() > 8 || hidden.iter().any(|&w| w == 0 || w > 1024) {
        bail!(
            "--hidden takes 1 to 8 widths in 1..=1024, got '{}'",
            a.hidden
        );
    }
    if a.episodes == 0 || a.updates == 0 || a.batch == 0 || a.batch > 65_536 {
        bail!("--episodes and --updates must be positive, --batch in 1..=65536");
    }
    if !(1..=1000).contains(&a.steps) {
        bail!("--steps must be in 1..=1000, got {}", a.steps);
    }
    if !(a.lr.is_finite() && a.lr > 0.0) {
        bail!("--lr must be a positive number, got {}", a.lr);
    }
    let t = DiffusionTraining {
        episodes: a.episodes,
        seed: a.demo_seed,
        model: DiffusionConfig {
            steps: a.steps,
            hidden,
            ..DiffusionConfig::default()
        },
        train: TrainConfig {
            updates: a.updates,
            batch: a.batch,
            lr: a.lr,
            seed: a.seed,
            ..TrainConfig::default()
        },
    };
    let start = std::time::Instant::now();
    let (policy, report, demos) = train_diffusion(a.scene, a.preset, &t, |u, loss| {
        eprintln!(
            "update {u:>7}: mean loss {loss:.4}, {:.0} s",
            start.elapsed().as_secs_f64()
        )
    })?;
    let provenance = serde_json::json!({
        "command": format!(
            "sa train-diffusion --scene {} --preset {} --episodes {} --demo-seed {} --updates {} --batch {} --lr {} --steps {} --hidden {} --seed {}",
            a.scene.name(), a.preset, a.episodes, a.demo_seed, a.updates, a.batch, a.lr, a.steps, a.hidden, a.seed
        ),
        "demonstrations": demos,
        "expert": format!("the shipped optimal pilot ({} preset), goal hidden from the model", a.preset),
    });
    let (body, json) = save(&policy, &t.train, &report, provenance);
    let (st, _) = write_weights(&a.save, &body, &json)?;
    println!(
        "diffusion copilot ({} scene, {} preset): {} pairs from {} of {} landed demonstrations, final loss {:.4}; saved {} in {:.0} s",
        a.scene.name(),
        a.preset,
        demos.pairs,
        demos.landed,
        demos.episodes,
        report.loss_curve.last().copied().unwrap_or(f32::NAN),
        st.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
