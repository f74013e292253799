//! `sa play`, `sa drive`, `sa hash` and `sa golden`: episodes with simple policies, the
//! JSON-lines driver on stdin/stdout, and the hashes that pin determinism.

use std::io::{BufRead, Write};

use anyhow::{Context, Result, bail};
use clap::ValueEnum;

use shared_autonomy::episode::Episode;
use shared_autonomy::pilots::{HeuristicLander, HeuristicQuadrotor};
use shared_autonomy::sim::jsonl_driver::Driver;
use shared_autonomy::sim::rng::SimRng;
use shared_autonomy::sim::{
    Env, Lander, LanderConfig, Outcome, Preset, Quadrotor, QuadrotorConfig, SceneKind,
};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Policy {
    /// Uniformly random actions.
    Random,
    /// Always the no-op.
    Noop,
    /// A hand-written controller that knows the goal.
    Heuristic,
    /// The actions given with --script, cycled.
    Script,
}

fn parse_script(script: Option<&str>, n_actions: usize) -> Result<Vec<usize>> {
    let Some(script) = script else {
        bail!("--policy script needs --script, e.g. --script 4,4,1,0");
    };
    let mut out = Vec::new();
    for part in script.split(',') {
        let part = part.trim();
        let a: usize = part
            .parse()
            .with_context(|| format!("--script: '{part}' is not an action index"))?;
        if a >= n_actions {
            bail!("--script: action {a} out of range 0..{n_actions}");
        }
        out.push(a);
    }
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
pub fn play(
    scene: SceneKind,
    preset: Preset,
    policy: Policy,
    script: Option<String>,
    episodes: u32,
    seed: u64,
    gym: bool,
    json: bool,
) -> Result<()> {
    if gym && scene != SceneKind::Lander {
        bail!("--gym applies to the lander only");
    }
    let mut env: Box<dyn Env> = match scene {
        SceneKind::Lander => Box::new(Lander::new(LanderConfig {
            preset,
            ..if gym {
                LanderConfig::gym()
            } else {
                LanderConfig::default()
            }
        })),
        SceneKind::Quadrotor => Box::new(Quadrotor::new(QuadrotorConfig::default())),
    };
    let n_actions = env.action_space().len();
    let script = match policy {
        Policy::Script => parse_script(script.as_deref(), n_actions)?,
        _ => Vec::new(),
    };
    let mut rng = SimRng::new(seed ^ 0x0005_eed0_fa11);
    let mut counts = [0u32; Outcome::ALL.len()];
    let mut total_return = 0.0f64;
    if !json {
        println!(
            "{:>6} {:>8} {:>18} {:>6} {:>10}",
            "ep", "seed", "outcome", "steps", "return"
        );
    }
    for ep in 0..episodes {
        let ep_seed = seed + ep as u64;
        let mut episode = Episode::begin(env.as_mut(), ep, ep_seed);
        let mut ret = 0.0f64;
        let outcome = loop {
            let t = env.steps() as usize;
            let obs = episode.obs();
            let action = match policy {
                Policy::Random => rng.int_inclusive(0, n_actions as i64 - 1) as usize,
                Policy::Noop => env.noop_action(),
                Policy::Script => script[t % script.len()],
                Policy::Heuristic => match scene {
                    SceneKind::Lander => {
                        HeuristicLander.act(obs, env.goal()[0], env.action_space())
                    }
                    SceneKind::Quadrotor => HeuristicQuadrotor.act(obs, &env.goal()),
                },
            };
            let tick = episode.step(env.as_mut(), action, None);
            ret += tick.step.reward.total() as f64;
            if let Some(o) = tick.step.outcome {
                break o;
            }
        };
        let idx = Outcome::ALL.iter().position(|o| *o == outcome).unwrap_or(0);
        counts[idx] += 1;
        total_return += ret;
        if json {
            println!(
                "{}",
                serde_json::json!({"episode": ep, "seed": ep_seed, "outcome": outcome.name(),
                    "steps": env.steps(), "return": ret})
            );
        } else {
            println!(
                "{:>6} {:>8} {:>18} {:>6} {:>10.2}",
                ep,
                ep_seed,
                outcome.name(),
                env.steps(),
                ret
            );
        }
    }
    if !json {
        let n = episodes.max(1) as f64;
        let summary: Vec<String> = Outcome::ALL
            .iter()
            .zip(counts)
            .map(|(o, c)| format!("{} {:.3}", o.name(), c as f64 / n))
            .collect();
        println!(
            "{} episodes, mean return {:.2}; {}",
            episodes,
            total_return / n,
            summary.join(", ")
        );
    }
    Ok(())
}

/// Answers driver requests, one JSON line in, one out, until stdin ends.
pub fn drive() -> Result<()> {
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut driver = Driver::default();
    let mut input = stdin.lock();
    let mut line = Vec::new();
    loop {
        line.clear();
        // Bytes, not text: a line that is not UTF-8 gets an error answer, not the end.
        if input
            .read_until(b'\n', &mut line)
            .context("reading stdin")?
            == 0
        {
            return Ok(());
        }
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        writeln!(out, "{}", driver.handle_bytes(&line))?;
        out.flush()?;
    }
}

/// The trajectory hash of one episode (the page computes the same).
pub fn hash(scene: SceneKind, seed: u64, actions: &str) -> Result<()> {
    let actions = shared_autonomy::sim::hash::parse_actions(actions)
        .map_err(|e| anyhow::anyhow!("--actions: {e}"))?;
    let n = scene.spec().actions.len();
    if let Some(a) = actions.iter().find(|&&a| a >= n) {
        bail!("--actions: action {a} out of range 0..{n}");
    }
    println!(
        "{:#018x}",
        shared_autonomy::sim::hash::episode_hash(scene, seed, &actions)
    );
    Ok(())
}

/// Prints the golden hashes as constants for `src/golden.rs`, saying which moved.
pub fn golden() -> Result<()> {
    for (name, now, committed) in shared_autonomy::golden::all() {
        let note = if now == committed {
            String::new()
        } else {
            format!(" // was {committed:#018x}")
        };
        println!("pub const {name}: u64 = {now:#018x};{note}");
    }
    Ok(())
}
