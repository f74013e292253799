//! Subcommands of the native CLI. Errors surface as `anyhow` messages with exit code 2;
//! nothing here panics on bad input.

use std::io::{BufRead, Write};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};

use shared_autonomy::pilots::{HeuristicLander, HeuristicQuadrotor};
use shared_autonomy::protocol::Session;
use shared_autonomy::sim::rng::SimRng;
use shared_autonomy::sim::{
    Env, Lander, LanderConfig, Outcome, Quadrotor, QuadrotorConfig, SceneKind,
};

#[derive(Parser)]
#[command(
    name = "sa",
    version,
    about = "Shared autonomy via deep RL: simulator and experiments"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Policy {
    /// Uniformly random actions.
    Random,
    /// Always the no-op.
    Noop,
    /// A hand-written controller that knows the goal.
    Heuristic,
    /// The actions given with --script, cycled.
    Script,
}

#[derive(Subcommand)]
enum Command {
    /// Play seeded episodes with a simple policy and print each outcome.
    Play {
        #[arg(long, default_value = "lander")]
        scene: SceneKind,
        #[arg(long, value_enum, default_value = "heuristic")]
        policy: Policy,
        /// Comma-separated action indices for --policy script.
        #[arg(long)]
        script: Option<String>,
        #[arg(long, default_value_t = 10)]
        episodes: u32,
        /// Episode i uses seed + i; the random policy draws from its own stream of this seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Gymnasium's task (centre pad, four actions) instead of the paper's.
        #[arg(long)]
        gym: bool,
        /// Print one JSON line per episode instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Speak the line-delimited JSON protocol on stdin/stdout (see `protocol.rs`).
    Protocol,
}

pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Play {
            scene,
            policy,
            script,
            episodes,
            seed,
            gym,
            json,
        } => play(scene, policy, script, episodes, seed, gym, json),
        Command::Protocol => protocol(),
    }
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

fn play(
    scene: SceneKind,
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
        SceneKind::Lander => Box::new(Lander::new(if gym {
            LanderConfig::gym()
        } else {
            LanderConfig::default()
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
        let mut obs = env.reset(ep_seed);
        let mut ret = 0.0f64;
        let outcome = loop {
            let t = env.steps() as usize;
            let action = match policy {
                Policy::Random => rng.int_inclusive(0, n_actions as i64 - 1) as usize,
                Policy::Noop => env.noop_action(),
                Policy::Script => script[t % script.len()],
                Policy::Heuristic => match scene {
                    SceneKind::Lander => {
                        HeuristicLander.act(&obs, env.goal()[0], env.action_space())
                    }
                    SceneKind::Quadrotor => HeuristicQuadrotor.act(&obs, &env.goal()),
                },
            };
            let step = env.step(action);
            ret += step.reward.total() as f64;
            obs = step.obs;
            if let Some(o) = step.outcome {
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

fn protocol() -> Result<()> {
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut session = Session::default();
    for line in stdin.lock().lines() {
        let line = line.context("reading stdin")?;
        if line.trim().is_empty() {
            continue;
        }
        writeln!(out, "{}", session.handle(&line))?;
        out.flush()?;
    }
    Ok(())
}
