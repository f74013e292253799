//! Subcommands of the native CLI. Errors surface as `anyhow` messages with exit code 2;
//! nothing here panics on bad input.

mod experiments;
mod plot;
mod render;
mod study;

use std::io::{BufRead, Write};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};

use shared_autonomy::agent::copilot::{Copilot, PilotInput};
use shared_autonomy::agent::dqn::DqnConfig;
use shared_autonomy::agent::weights;
use shared_autonomy::experiments::{
    EpisodeRecord, Selection, episode_seed, run_episode, train_optimal_pilot,
};
use shared_autonomy::pilots::{HeuristicLander, HeuristicQuadrotor, PilotKind};
use shared_autonomy::protocol::Session;
use shared_autonomy::sim::rng::SimRng;
use shared_autonomy::sim::{
    Env, Lander, LanderConfig, Outcome, Quadrotor, QuadrotorConfig, SceneKind, make_env,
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
    /// Train a copilot online with a simulated pilot (Algorithm 1) and report its rates.
    TrainCopilot(TrainArgs),
    /// Train the optimal pilot (a DQN that sees the goal, with distance shaping) and save it.
    TrainPilot {
        #[arg(long, default_value = "lander")]
        scene: SceneKind,
        #[arg(long, default_value_t = 3000)]
        episodes: u32,
        /// Environment steps at most (the authors' budget is 500k).
        #[arg(long, default_value_t = 500_000)]
        steps: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Save as PATH.safetensors and PATH.json (the shipped ones are
        /// assets/pilots/SCENE-optimal).
        #[arg(long)]
        save: std::path::PathBuf,
    },
    /// Reproduce one of the paper's simulation results (tables, curves, alpha sweep).
    Experiment(experiments::ExperimentArgs),
    /// Draw one episode into PNG frames with the page's renderer (offscreen, e.g. lavapipe).
    Render(render::RenderArgs),
    /// Print the trajectory hash of one episode: reset with --seed, then --actions in order
    /// (the page computes the same hash; equal hashes mean bit-identical trajectories).
    Hash {
        #[arg(long, default_value = "lander")]
        scene: SceneKind,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Comma-separated action indices.
        #[arg(long, default_value = "")]
        actions: String,
    },
    /// Simulation steps and copilot updates per second on one core (the page's `saSpeed`
    /// measures the same work, for the wasm / native ratio).
    Speed {
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        #[arg(long)]
        json: bool,
    },
    /// Check a study file and, optionally, a participant URL's parameters; print the orders.
    CheckStudy(study::CheckArgs),
    /// Analyse exported study sessions: rates, RM-ANOVA, binomial tests, questionnaires,
    /// figures.
    Analyze(study::AnalyzeArgs),
    /// Receive study uploads over HTTP (POST /upload) and store them as files.
    Receive(study::ReceiveArgs),
    /// Load a saved copilot and print its Q values for one input.
    CopilotQ {
        /// PATH of PATH.safetensors and PATH.json.
        #[arg(long)]
        weights: std::path::PathBuf,
        #[arg(long, default_value = "lander")]
        scene: SceneKind,
        /// Comma-separated network input (observation then pilot embedding).
        #[arg(long)]
        input: String,
    },
}

#[derive(clap::Args)]
struct TrainArgs {
    #[arg(long, default_value = "lander")]
    scene: SceneKind,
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
        Command::CheckStudy(a) => study::check(a),
        Command::Speed { seconds, json } => {
            let clock = std::time::Instant::now();
            let now = move || clock.elapsed().as_secs_f64();
            let figures = shared_autonomy::experiments::speed::measure(&now, seconds);
            if json {
                println!("{}", serde_json::to_string(&figures)?);
            } else {
                println!(
                    "lander steps/s {:.0}, quadrotor steps/s {:.0}, copilot updates/s (batch 32) {:.0}",
                    figures.lander_steps_per_s,
                    figures.quadrotor_steps_per_s,
                    figures.updates_per_s
                );
            }
            Ok(())
        }
        Command::Analyze(a) => study::analyze(a),
        Command::Receive(a) => study::receive(a),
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
        Command::TrainCopilot(args) => train_copilot(args),
        Command::TrainPilot {
            scene,
            episodes,
            steps,
            seed,
            save,
        } => train_pilot(scene, episodes, steps, seed, &save),
        Command::Experiment(args) => experiments::experiment(args),
        Command::Render(args) => render::render(args),
        Command::Hash {
            scene,
            seed,
            actions,
        } => {
            let actions = shared_autonomy::sim::hash::parse_actions(&actions)
                .map_err(|e| anyhow::anyhow!("--actions: {e}"))?;
            let n = make_env(scene).action_space().len();
            if let Some(a) = actions.iter().find(|&&a| a >= n) {
                bail!("--actions: action {a} out of range 0..{n}");
            }
            println!(
                "{:#018x}",
                shared_autonomy::sim::hash::episode_hash(scene, seed, &actions)
            );
            Ok(())
        }
        Command::CopilotQ {
            weights,
            scene,
            input,
        } => copilot_q(&weights, scene, &input),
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

fn train_copilot(args: TrainArgs) -> Result<()> {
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
    let mut pilot = pilot_kind.make(scene)?;
    let input = if no_pilot_input {
        PilotInput::None
    } else {
        PilotInput::OneHot
    };
    let mut copilot = Copilot::new(
        env.obs_dim(),
        env.action_space(),
        input,
        alpha,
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
        save_copilot(&copilot, scene, seed, &path)?;
    }
    Ok(())
}

/// Writes PATH.safetensors and PATH.json, creating the folder.
fn save_copilot(
    copilot: &Copilot,
    scene: SceneKind,
    seed: u64,
    path: &std::path::Path,
) -> Result<()> {
    let (body, meta) = weights::save(copilot, scene.name(), seed);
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

fn train_pilot(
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
    save_copilot(&net, scene, seed, path)
}

fn copilot_q(path: &std::path::Path, scene: SceneKind, input: &str) -> Result<()> {
    let (st, js) = (
        path.with_extension("safetensors"),
        path.with_extension("json"),
    );
    let body = std::fs::read(&st).with_context(|| format!("reading {}", st.display()))?;
    let json = std::fs::read_to_string(&js).with_context(|| format!("reading {}", js.display()))?;
    let env = make_env(scene);
    let mut copilot = weights::load_new(
        scene.name(),
        env.obs_dim(),
        env.action_space(),
        &body,
        &json,
    )
    .with_context(|| format!("loading {}", st.display()))?;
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
