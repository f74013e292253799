//! The native CLI: arguments and dispatch; each command family lives in its own file.
//! Errors surface as `anyhow` messages with exit code 2; nothing here panics on bad input.

mod diffusion;
mod experiments;
mod play;
mod receiver;
mod rehearse;
mod render;
mod study;
mod train;

use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};

use sa_sim::{Preset, SceneKind};

use play::Policy;
use train::TrainArgs;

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

#[derive(Subcommand)]
enum Command {
    /// Play seeded episodes with a simple policy and print each outcome.
    Play {
        #[arg(long, default_value = "lander")]
        scene: SceneKind,
        /// paper or authors: the lander's engines and rules (see `crates/sim/src/preset.rs`).
        #[arg(long, default_value = "paper")]
        preset: Preset,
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
    /// Drive a scene over JSON lines on stdin/stdout (see `crates/sim/src/jsonl_driver.rs`).
    #[command(alias = "protocol")]
    Drive,
    /// Train a copilot online with a simulated pilot (Algorithm 1) and report its rates.
    TrainCopilot(TrainArgs),
    /// Train the optimal pilot (a DQN that sees the goal, with distance shaping) and save it.
    TrainPilot {
        #[arg(long, default_value = "lander")]
        scene: SceneKind,
        /// paper or authors: the scene's engines and rules the pilot learns under (shipped:
        /// assets/pilots/SCENE-optimal and, for the lander, lander-optimal-authors).
        #[arg(long, default_value = "paper")]
        preset: Preset,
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
    /// Train the supervised goal decoder (an LSTM predicting the goal from the pilot's
    /// observations and actions) on a simulated pilot's rollouts, and save it.
    TrainGoalDecoder(train::GoalDecoderArgs),
    /// Train the diffusion copilot (a denoising diffusion model of the optimal pilot's action
    /// given the observation, the goal hidden) on the optimal pilot's demonstrations, and save
    /// it.
    TrainDiffusion(diffusion::DiffusionArgs),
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
    /// Print the golden hashes as the constants of `crates/episode/src/golden.rs` (to re-mint them after a
    /// deliberate change), marking those that moved.
    Golden,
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
    /// Rehearse a study before recruiting anyone: simulated participants through the page's
    /// exact protocol, written as sessions for `sa analyze`, with the power to detect the
    /// effect (--power); or replay a recorded session bit for bit (--replay).
    Rehearse(rehearse::RehearseArgs),
    /// Receive study uploads over HTTP (POST /upload, pieces to /piece, numbers from
    /// /assign) and store them as files.
    Receive(receiver::ReceiveArgs),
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
            let figures = sa_experiments::speed::measure(&now, seconds);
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
        Command::Rehearse(a) => rehearse::rehearse(a),
        Command::Receive(a) => receiver::receive(a),
        Command::Play {
            scene,
            preset,
            policy,
            script,
            episodes,
            seed,
            gym,
            json,
        } => play::play(scene, preset, policy, script, episodes, seed, gym, json),
        Command::Drive => play::drive(),
        Command::Golden => play::golden(),
        Command::TrainCopilot(args) => train::train_copilot(args),
        Command::TrainPilot {
            scene,
            preset,
            episodes,
            steps,
            seed,
            save,
        } => train::train_pilot(scene, preset, episodes, steps, seed, &save),
        Command::Experiment(args) => experiments::experiment(args),
        Command::TrainGoalDecoder(args) => train::train_goal_decoder(args),
        Command::TrainDiffusion(args) => diffusion::train(args),
        Command::Render(args) => render::render(args),
        Command::Hash {
            scene,
            seed,
            actions,
        } => play::hash(scene, seed, &actions),
        Command::CopilotQ {
            weights,
            scene,
            input,
        } => train::copilot_q(&weights, scene, &input),
    }
}
