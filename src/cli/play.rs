//! `sa play`, `sa drive`, `sa hash` and `sa golden`: arguments and printing around the
//! library's simple-policy episodes (`experiments::play`), its JSON-lines driver on
//! stdin/stdout, and the hashes that pin determinism.

use std::io::{BufRead, Write};

use anyhow::{Context, Result, bail};
use clap::ValueEnum;

use sa_experiments::play::{self, SimplePolicy};
use sa_sim::EnvConfig;
use sa_sim::jsonl_driver::Driver;
use sa_sim::{Preset, SceneKind};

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
    let cfg = if gym {
        EnvConfig::gym_lander()
    } else {
        EnvConfig::new(scene)
    }
    .preset(preset);
    let policy = match policy {
        Policy::Random => SimplePolicy::Random,
        Policy::Noop => SimplePolicy::Noop,
        Policy::Heuristic => SimplePolicy::Heuristic,
        Policy::Script => {
            let Some(script) = script else {
                bail!("--policy script needs --script, e.g. --script 4,4,1,0");
            };
            let n_actions = cfg.build()?.action_space().len();
            SimplePolicy::script(&script, n_actions).context("--script")?
        }
    };
    if !json {
        println!(
            "{:>6} {:>8} {:>18} {:>6} {:>10}",
            "ep", "seed", "outcome", "steps", "return"
        );
    }
    let summary = play::play(&cfg, &policy, episodes, seed, |p| {
        if json {
            println!(
                "{}",
                serde_json::json!({"episode": p.episode, "seed": p.seed, "outcome": p.outcome.name(),
                    "steps": p.steps, "return": p.ret})
            );
        } else {
            println!(
                "{:>6} {:>8} {:>18} {:>6} {:>10.2}",
                p.episode,
                p.seed,
                p.outcome.name(),
                p.steps,
                p.ret
            );
        }
    })?;
    if !json {
        let shares: Vec<String> = summary
            .shares
            .iter()
            .map(|(o, s)| format!("{} {s:.3}", o.name()))
            .collect();
        println!(
            "{} episodes, mean return {:.2}; {}",
            summary.episodes,
            summary.mean_return,
            shares.join(", ")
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
    let actions =
        sa_sim::hash::parse_actions(actions).map_err(|e| anyhow::anyhow!("--actions: {e}"))?;
    let n = scene.spec().actions.len();
    if let Some(a) = actions.iter().find(|&&a| a >= n) {
        bail!("--actions: action {a} out of range 0..{n}");
    }
    println!(
        "{:#018x}",
        sa_sim::hash::episode_hash(scene, seed, &actions)
    );
    Ok(())
}

/// Prints the golden hashes as constants for `crates/episode/src/golden.rs`, saying which moved.
pub fn golden() -> Result<()> {
    for (name, now, committed) in sa_episode::golden::all() {
        let note = if now == committed {
            String::new()
        } else {
            format!(" // was {committed:#018x}")
        };
        println!("pub const {name}: u64 = {now:#018x};{note}");
    }
    Ok(())
}
