//! `sa train-copilot`, `sa train-pilot` and `sa copilot-q`: a copilot trained online with a
//! simulated pilot (Algorithm 1), the optimal pilot's training, and a saved copilot's Q values.

use std::path::Path;

use anyhow::{Context, Result, bail};

use shared_autonomy::agent::copilot::{Copilot, PilotInput};
use shared_autonomy::agent::dqn::DqnConfig;
use shared_autonomy::agent::weights;
use shared_autonomy::episode::{EpisodeRecord, episode_seed, run_episode};
use shared_autonomy::experiments::{Selection, train_optimal_pilot};
use shared_autonomy::pilots::PilotKind;
use shared_autonomy::sim::{SceneKind, make_env};

#[derive(clap::Args)]
pub struct TrainArgs {
    #[arg(long, default_value = "lander")]
    pub scene: SceneKind,
    /// none, sensor, goal-signal, laggy, noisy, optimal or heuristic.
    #[arg(long, default_value = "laggy")]
    pilot: PilotKind,
    /// Control-sharing tolerance; 0 is the copilot alone (epsilon-greedy exploration).
    #[arg(long, default_value_t = 0.8)]
    alpha: f32,
    #[arg(long, default_value_t = 500)]
    episodes: u32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The copilot does not see the pilot's action (the solo copilot).
    #[arg(long)]
    no_pilot_input: bool,
    /// Print one JSON record per episode.
    #[arg(long)]
    json: bool,
    /// Save the trained copilot as PATH.safetensors and PATH.json.
    #[arg(long)]
    save: Option<std::path::PathBuf>,
}

pub fn train_copilot(args: TrainArgs) -> Result<()> {
    let TrainArgs {
        scene,
        pilot: pilot_kind,
        alpha,
        episodes,
        seed,
        no_pilot_input,
        json,
        save,
    } = args;
    if !(0.0..=1.0).contains(&alpha) {
        bail!("--alpha must be in [0, 1], got {alpha}");
    }
    let mut env = make_env(scene);
    let spec = scene.spec();
    let mut pilot = pilot_kind.make(scene)?;
    let input = if no_pilot_input {
        PilotInput::None
    } else {
        PilotInput::OneHot
    };
    let mut copilot = Copilot::new(
        spec.obs_dim,
        spec.actions,
        input,
        DqnConfig::default(),
        seed,
    );
    let start = std::time::Instant::now();
    let mut records = Vec::with_capacity(episodes as usize);
    for ep in 0..episodes {
        let ep_seed = episode_seed(seed, ep);
        let r = run_episode(
            env.as_mut(),
            pilot.as_mut(),
            Some(&mut copilot),
            alpha,
            ep,
            ep_seed,
            true,
        );
        if json {
            println!("{}", serde_json::to_string(&r)?);
        }
        records.push(r);
        if !json && (ep + 1) % 50 == 0 {
            let last = &records[records.len() - 50..];
            eprintln!(
                "episode {:>5}: last 50 success {:.2} crash {:.2}, mean return {:>8.1}, {:.0} s",
                ep + 1,
                rate(last, |r| r.success),
                rate(last, |r| r.crash),
                last.iter()
                    .map(|r| r.return_general + r.return_feedback)
                    .sum::<f64>()
                    / 50.0,
                start.elapsed().as_secs_f64()
            );
        }
    }
    let tail = &records[records.len().saturating_sub(100)..];
    if !json {
        println!(
            "pilot {} + copilot (alpha {alpha}, seed {seed}): last {} episodes success {:.3}, crash {:.3}; {} episodes in {:.1} s",
            pilot.name(),
            tail.len(),
            rate(tail, |r| r.success),
            rate(tail, |r| r.crash),
            episodes,
            start.elapsed().as_secs_f64()
        );
    }
    if let Some(path) = save {
        save_copilot(&copilot, scene, seed, alpha, &path)?;
    }
    Ok(())
}

/// Writes PATH.safetensors and PATH.json, creating the folder.
fn save_copilot(
    copilot: &Copilot,
    scene: SceneKind,
    seed: u64,
    alpha: f32,
    path: &std::path::Path,
) -> Result<()> {
    let (body, meta) = weights::save(copilot, scene.name(), seed, alpha);
    let (st, js) = (
        path.with_extension("safetensors"),
        path.with_extension("json"),
    );
    if let Some(dir) = st.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&st, body).with_context(|| format!("writing {}", st.display()))?;
    std::fs::write(&js, meta).with_context(|| format!("writing {}", js.display()))?;
    eprintln!("saved {} and {}", st.display(), js.display());
    Ok(())
}

pub fn train_pilot(
    scene: SceneKind,
    episodes: u32,
    steps: u64,
    seed: u64,
    path: &std::path::Path,
) -> Result<()> {
    let cfg = DqnConfig {
        total_steps: steps,
        ..DqnConfig::default()
    };
    let start = std::time::Instant::now();
    let mut window: Vec<EpisodeRecord> = Vec::new();
    let mut done = 0u32;
    let select = Selection {
        every: 100,
        episodes: 100,
    };
    let net = train_optimal_pilot(
        scene,
        episodes,
        seed,
        cfg,
        select,
        |r| {
            window.push(r.clone());
            done += 1;
            if window.len() == 100 {
                eprintln!(
                    "episode {done:>5}: last 100 success {:.2} crash {:.2}, return {:>7.1}, {:.0} s",
                    rate(&window, |r| r.success),
                    rate(&window, |r| r.crash),
                    window
                        .iter()
                        .map(|r| r.return_general + r.return_feedback)
                        .sum::<f64>()
                        / 100.0,
                    start.elapsed().as_secs_f64()
                );
                window.clear();
            }
        },
        |ep, r| {
            eprintln!(
                "  check after {ep} episodes, greedy on held-out seeds: success {:.2} crash {:.2}",
                r.success, r.crash
            )
        },
    );
    println!(
        "trained the {} optimal pilot: {done} episodes, {} steps, {:.0} s",
        scene.name(),
        net.dqn.env_steps,
        start.elapsed().as_secs_f64()
    );
    save_copilot(&net, scene, seed, 0.0, path)
}

/// Reads PATH.safetensors and PATH.json as a copilot for `scene`.
pub fn read_copilot(path: &Path, scene: SceneKind) -> Result<Copilot> {
    let (st, js) = (
        path.with_extension("safetensors"),
        path.with_extension("json"),
    );
    let body = std::fs::read(&st).with_context(|| format!("reading {}", st.display()))?;
    let json = std::fs::read_to_string(&js).with_context(|| format!("reading {}", js.display()))?;
    weights::load_for(scene.spec(), &body, Some(&json))
        .with_context(|| format!("loading {}", st.display()))
}

pub fn copilot_q(path: &std::path::Path, scene: SceneKind, input: &str) -> Result<()> {
    let mut copilot = read_copilot(path, scene)?;
    let x: Vec<f32> = input
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f32>()
                .with_context(|| format!("--input: '{v}' is not a number"))
        })
        .collect::<Result<_>>()?;
    if x.len() != copilot.dqn.input_dim() {
        bail!(
            "--input has {} values, the copilot takes {}",
            x.len(),
            copilot.dqn.input_dim()
        );
    }
    println!("{}", serde_json::to_string(&copilot.dqn.q_values(&x))?);
    Ok(())
}

fn rate(records: &[EpisodeRecord], f: impl Fn(&EpisodeRecord) -> bool) -> f64 {
    if records.is_empty() {
        return 0.0;
    }
    records.iter().filter(|r| f(r)).count() as f64 / records.len() as f64
}
