//! `sa train-copilot`, `sa train-pilot` and `sa copilot-q`: a copilot trained online with a
//! simulated pilot (Algorithm 1), the optimal pilot's training, and a saved copilot's Q values.

use std::path::Path;

use anyhow::{Context, Result, bail};

use sa_agent::copilot::Copilot;
use sa_agent::dqn::{DqnConfig, TargetPeriod};
use sa_agent::encoder::Recurrence;
use sa_agent::sharing::{SharingRule, check_alpha};
use sa_agent::weights;
use sa_episode::episode::EpisodeRecord;
use sa_episode::pilots::PilotKind;
use sa_episode::pilots::decoding::{CopilotPlan, DEFAULT_BETA, DecoderKind, chosen_alpha};
use sa_experiments::files::write_weights;
use sa_experiments::{
    CopilotSpec, Rates, RunSpec, Selection, copilot_for, intervention_rate, learner_config,
    run_with, train_optimal_pilot,
};
use sa_sim::{Preset, SceneKind};

#[derive(clap::Args)]
pub struct TrainArgs {
    #[arg(long, default_value = "lander")]
    pub scene: SceneKind,
    /// paper (the paper's text) or authors (what their notebooks ran): the scene's engines
    /// and rules, the pilots, control sharing and the learner (see `crates/sim/src/preset.rs`).
    #[arg(long, default_value = "paper")]
    pub preset: Preset,
    /// none, sensor, goal-signal, laggy, noisy, optimal or heuristic.
    #[arg(long, default_value = "laggy")]
    pilot: PilotKind,
    /// Control-sharing tolerance; 0 is the copilot alone (epsilon-greedy exploration).
    /// Default: 0.8 for the raw embedding, the documented alpha of the pilot and decoder
    /// otherwise (`chosen_alpha` in crates/episode/src/pilots/decoding.rs).
    #[arg(long)]
    alpha: Option<f32>,
    /// Episodes at most (default: 500 under the paper's preset, no limit under the authors').
    #[arg(long)]
    episodes: Option<u32>,
    /// Environment steps at most, the run ending with the episode that reaches them
    /// (default: none under the paper's preset, 500,000 under the authors').
    #[arg(long)]
    steps: Option<u64>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The copilot does not see the pilot's action (the solo copilot).
    #[arg(long)]
    no_pilot_input: bool,
    /// What the copilot sees of the pilot: raw (a one-hot of its action, the paper's main
    /// setting) or bayes (the most probable pad under the optimal pilot as the user model).
    #[arg(long, default_value = "raw")]
    decoder: DecoderKind,
    /// The Bayesian decoder's rationality (larger: the pilot is assumed closer to optimal).
    #[arg(long, default_value_t = DEFAULT_BETA)]
    beta: f32,
    /// Start the copilot from the optimal pilot's goal-conditioned network (needs a decoder
    /// other than raw), then fine-tune online (`DqnConfig::fine_tuning`: lr 1e-5, Huber 1,
    /// the target fixed at the start, anchor 1; the learner flags still apply).
    #[arg(long)]
    warm_start: bool,
    /// A decoded copilot learns without the shaping of the goal it believes in.
    #[arg(long)]
    no_decoded_shaping: bool,
    /// How control is shared: equation3 (the paper's, with --alpha), cascade (the authors'
    /// code's, with --alpha) or intervention (IDA's rule, no alpha: the pilot's action stands
    /// unless the copilot's is better under every goal, judged by the shipped optimal pilot's
    /// network). Variants: intervention-mean, intervention-goal-average. diffusion: the
    /// shipped diffusion copilot's action at level --gamma (no alpha, nothing learned); ida:
    /// that action where intervention's test passes. Default: the preset's (equation3 under
    /// paper, cascade under authors).
    #[arg(long)]
    sharing: Option<SharingRule>,
    /// The diffusion rules' level in [0, 1]: how far the pilot's action is diffused before
    /// it is denoised (default: the rule's chosen level, `DiffusionRule` in
    /// crates/agent/src/sharing.rs).
    #[arg(long)]
    gamma: Option<f32>,
    /// Do not learn: the copilot acts greedily through control sharing and stores nothing
    /// (to measure a warm start, or the copilot's untrained help).
    #[arg(long)]
    no_train: bool,
    /// Print one JSON record per episode.
    #[arg(long)]
    json: bool,
    /// Save the trained copilot as PATH.safetensors and PATH.json.
    #[arg(long)]
    save: Option<std::path::PathBuf>,
    /// Every 50 episodes, write one JSON line of the learner's figures (Q magnitude, TD
    /// error, gradient norms, replay content) to PATH: what to read when training diverges.
    #[arg(long)]
    diagnostics: Option<std::path::PathBuf>,
    #[command(flatten)]
    learner: LearnerArgs,
}

/// Overrides of the learner's hyperparameters, for studying its stability; unset ones keep
/// the preset's.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct LearnerArgs {
    /// Adam's learning rate.
    #[arg(long)]
    pub lr: Option<f32>,
    /// Decay the learning rate linearly to this by the step budget's end (the paper preset's
    /// default decays to 1e-5 over 500,000 steps; the same value as --lr keeps it constant).
    #[arg(long)]
    pub lr_end: Option<f32>,
    /// Target-network period.
    #[arg(long)]
    pub target_update: Option<u64>,
    /// Count the target period in environment steps instead of updates.
    #[arg(long)]
    pub target_in_env_steps: bool,
    /// Huber loss threshold.
    #[arg(long)]
    pub huber: Option<f32>,
    /// Global gradient-norm clip.
    #[arg(long)]
    pub grad_clip: Option<f32>,
    /// Replay capacity.
    #[arg(long)]
    pub buffer: Option<usize>,
    /// Share of assisted steps (alpha > 0) with a uniformly random action.
    #[arg(long)]
    pub sharing_epsilon: Option<f32>,
    /// Pull toward the target network's weights (L2-SP; with a warm start's fixed target,
    /// toward the starting weights): this times (w - w_target) is added to the gradient.
    #[arg(long)]
    pub anchor: Option<f32>,
    /// Prioritised replay with this exponent (0.6 is Schaul et al.'s; 0, the default, samples
    /// uniformly as the paper does).
    #[arg(long)]
    pub prioritized: Option<f32>,
    /// Prioritised replay's importance-sampling exponent at the start (it rises to 1 over the
    /// step budget).
    #[arg(long)]
    pub priority_beta: Option<f32>,
    /// A recurrent copilot: an LSTM reads the last N ticks' inputs (observation and pilot
    /// embedding) and its hidden state joins the current input at the Q network, so the
    /// pilot's past inputs count. Off by default (the paper's feed-forward copilot).
    #[arg(long, value_name = "N")]
    pub recurrent_window: Option<usize>,
    /// The recurrent copilot's LSTM units (default 16).
    #[arg(long, value_name = "UNITS", requires = "recurrent_window")]
    pub recurrent_hidden: Option<usize>,
    /// Ticks between two inputs of the recurrent copilot's window (default 1), so that a
    /// window of N covers N x STRIDE ticks.
    #[arg(long, value_name = "STRIDE", requires = "recurrent_window")]
    pub recurrent_stride: Option<usize>,
}

impl LearnerArgs {
    /// The preset's learner with these overrides, checked by `DqnConfig::validate` (its
    /// refusal names the flag that set the field).
    pub fn apply(&self, mut cfg: DqnConfig) -> Result<DqnConfig> {
        if let Some(v) = self.lr {
            cfg.lr = v;
        }
        if let Some(v) = self.lr_end {
            cfg.lr_end = Some(v);
        }
        if let Some(v) = self.target_update {
            cfg.target_update = v;
            if cfg.target_period == TargetPeriod::Never {
                cfg.target_period = TargetPeriod::Updates;
            }
        }
        if self.target_in_env_steps {
            cfg.target_period = TargetPeriod::EnvSteps;
        }
        let set = |field: &mut f32, v: Option<f32>| {
            if let Some(v) = v {
                *field = v;
            }
        };
        set(&mut cfg.huber_delta, self.huber);
        set(&mut cfg.grad_clip, self.grad_clip);
        set(&mut cfg.sharing_epsilon, self.sharing_epsilon);
        set(&mut cfg.anchor, self.anchor);
        set(&mut cfg.priority_exponent, self.prioritized);
        set(&mut cfg.priority_beta, self.priority_beta);
        if let Some(window) = self.recurrent_window {
            cfg.recurrent = Some(Recurrence {
                hidden: self.recurrent_hidden.unwrap_or(16),
                window,
                stride: self.recurrent_stride.unwrap_or(1),
            });
        }
        if let Some(v) = self.buffer {
            cfg.buffer_size = v;
        }
        cfg.validate().map_err(|e| {
            let flag = match e.field.as_str() {
                "lr" => "--lr",
                "lr_end" => "--lr-end",
                "target_update" => "--target-update",
                "huber_delta" => "--huber",
                "grad_clip" => "--grad-clip",
                "buffer_size" => "--buffer",
                "sharing_epsilon" => "--sharing-epsilon",
                "anchor" => "--anchor",
                "priority_exponent" => "--prioritized",
                "priority_beta" => "--priority-beta",
                "recurrent.window" => "--recurrent-window",
                "recurrent.hidden" => "--recurrent-hidden",
                "recurrent.stride" => "--recurrent-stride",
                other => other,
            };
            anyhow::anyhow!("{flag} must be {}, got {}", e.range, e.got)
        })?;
        Ok(cfg)
    }
}

pub fn train_copilot(args: TrainArgs) -> Result<()> {
    let TrainArgs {
        scene,
        preset,
        pilot: pilot_kind,
        alpha,
        episodes,
        steps,
        seed,
        no_pilot_input,
        decoder,
        beta,
        warm_start,
        no_decoded_shaping,
        sharing,
        gamma,
        no_train,
        json,
        save,
        diagnostics,
        learner,
    } = args;
    let mut rule = sharing.unwrap_or(SharingRule::of(preset));
    rule.check_alpha(alpha.is_some())?;
    if let Some(g) = gamma {
        rule = rule.with_gamma(g).context("--gamma")?;
    }
    // The diffusion copilot was trained beforehand: nothing to learn online.
    let no_train = no_train || matches!(rule, SharingRule::Diffusion(_));
    let alpha = match (alpha, decoder) {
        (Some(a), _) => a,
        (None, DecoderKind::Raw) => 0.8,
        (None, d) => chosen_alpha(pilot_kind, d, warm_start, !no_train).unwrap_or(0.8),
    };
    check_alpha(alpha).context("--alpha")?;
    let steps = steps.or(preset.run_steps());
    let episodes = episodes.unwrap_or(if steps.is_some() { u32::MAX } else { 500 });
    if no_pilot_input && (decoder != DecoderKind::Raw || warm_start) {
        bail!("--no-pilot-input trains the solo copilot: it takes no decoder or warm start");
    }
    let spec = RunSpec {
        scene,
        preset,
        pilot: pilot_kind,
        copilot: Some(CopilotSpec {
            alpha,
            pilot_input: !no_pilot_input,
            plan: CopilotPlan {
                decoder,
                beta,
                warm_start,
                decoded_shaping: !no_decoded_shaping,
                sharing: Some(rule),
            },
            learn: !no_train,
        }),
        episodes,
        steps,
        seed,
        solo_asked_twice: false,
        eval: Vec::new(),
        eval_episodes: 0,
    };
    // The run's learner (a warm start's is the fine-tuning one) with the flags applied.
    let cfg = learner.apply(learner_config(&spec))?;
    let mut copilot = copilot_for(&spec, cfg)?.expect("the spec has a copilot");
    let mut diag = match &diagnostics {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    let start = std::time::Instant::now();
    // The last 50 episodes, for the progress line and the diagnostics.
    let mut window: Vec<EpisodeRecord> = Vec::with_capacity(50);
    let mut failed: Option<anyhow::Error> = None;
    let mut on_episode = |r: &EpisodeRecord, copilot: Option<&mut Copilot>| {
        if failed.is_some() {
            return;
        }
        if json {
            println!("{}", serde_json::to_string(r).expect("records serialise"));
        }
        window.push(r.clone());
        if window.len() < 50 {
            return;
        }
        let last = Rates::of(&window);
        let ep = r.episode + 1;
        if let (Some(out), Some(c)) = (diag.as_mut(), copilot) {
            use std::io::Write;
            let line = serde_json::json!({
                "episode": ep,
                "success": last.success,
                "crash": last.crash,
                "return": last.reward,
                "learner": c.take_stats(),
                "replay": c.replay_summary(),
            });
            if let Err(e) = writeln!(out, "{line}").and_then(|()| out.flush()) {
                failed = Some(anyhow::Error::from(e).context("writing the diagnostics"));
            }
        }
        if !json {
            eprintln!(
                "episode {ep:>5}: last 50 success {:.2} crash {:.2}, mean return {:>8.1}, {:.0} s",
                last.success,
                last.crash,
                last.reward,
                start.elapsed().as_secs_f64()
            );
        }
        window.clear();
    };
    let result = run_with(&spec, Some(&mut copilot), &mut on_episode)?;
    if let Some(e) = failed {
        return Err(e);
    }
    let records = result.records;
    if records.is_empty() {
        bail!("no episode ran: --episodes or --steps is 0");
    }
    let env_steps: u64 = records.iter().map(|r| u64::from(r.steps)).sum();
    let tail = &records[records.len().saturating_sub(100)..];
    let rates = Rates::of(tail);
    if !json {
        let shared = if rule.takes_alpha() {
            format!("{rule}, alpha {alpha}")
        } else {
            let judge = copilot
                .judge()
                .map_or("no judge".into(), |j| j.source.clone());
            format!(
                "{rule} judged by {judge}, intervention rate {:.3}",
                intervention_rate(tail)
            )
        };
        println!(
            "pilot {pilot_kind} + copilot ({preset} preset, {shared}, seed {seed}): last {} episodes success {:.3}, crash {:.3}; {} episodes, {env_steps} steps in {:.1} s",
            tail.len(),
            rates.success,
            rates.crash,
            records.len(),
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
    let (st, js) = write_weights(path, &body, &meta)?;
    eprintln!("saved {} and {}", st.display(), js.display());
    Ok(())
}

pub fn train_pilot(
    scene: SceneKind,
    preset: Preset,
    episodes: u32,
    steps: u64,
    seed: u64,
    path: &std::path::Path,
) -> Result<()> {
    // The shipped pilots were trained with the paper's hyperparameters under either preset.
    let cfg = DqnConfig {
        total_steps: steps,
        target_period: DqnConfig::for_preset(preset).target_period,
        ..DqnConfig::paper_hyperparameters()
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
        preset,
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
                    Rates::of(&window).success,
                    Rates::of(&window).crash,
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
        "trained the {} optimal pilot ({preset} preset): {done} episodes, {} steps, {:.0} s",
        scene.name(),
        net.env_steps(),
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
    if x.len() != copilot.input_dim() {
        bail!(
            "--input has {} values, the copilot takes {}",
            x.len(),
            copilot.input_dim()
        );
    }
    println!("{}", serde_json::to_string(&copilot.q_values(&x))?);
    Ok(())
}

#[derive(clap::Args)]
pub struct GoalDecoderArgs {
    #[arg(long, default_value = "lander")]
    scene: SceneKind,
    #[arg(long, default_value = "paper")]
    preset: Preset,
    /// The pilot whose rollouts it learns from (shipped: laggy).
    #[arg(long, default_value = "laggy")]
    pilot: PilotKind,
    /// Training rollouts (the authors: 1,000).
    #[arg(long, default_value_t = 1000)]
    episodes: u32,
    #[arg(long, default_value_t = 30)]
    epochs: u32,
    /// LSTM units (the authors: 32).
    #[arg(long, default_value_t = 32)]
    hidden: usize,
    /// Adam's learning rate (the authors: 1e-2).
    #[arg(long, default_value_t = 1e-2)]
    lr: f32,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Save as PATH.safetensors (the record embedded) and PATH.json (the shipped ones are
    /// assets/decoders/SCENE-PILOT).
    #[arg(long)]
    save: std::path::PathBuf,
}

pub fn train_goal_decoder(a: GoalDecoderArgs) -> Result<()> {
    use sa_experiments::goal_decoder::{GoalDecoderTraining, train_goal_decoder};
    if a.episodes == 0 || a.epochs == 0 || a.hidden == 0 || a.hidden > 1024 {
        bail!("--episodes and --epochs must be positive, --hidden in 1..=1024");
    }
    if !(a.lr.is_finite() && a.lr > 0.0) {
        bail!("--lr must be a positive number, got {}", a.lr);
    }
    let cfg = GoalDecoderTraining {
        episodes: a.episodes,
        epochs: a.epochs,
        hidden: a.hidden,
        lr: a.lr,
        seed: a.seed,
        ..GoalDecoderTraining::default()
    };
    let start = std::time::Instant::now();
    let (net, meta) =
        train_goal_decoder(a.scene, a.preset, a.pilot, cfg, |epoch, mse, nearest| {
            eprintln!(
                "epoch {epoch:>3}: held-out mean squared error {mse:.4}{}, {:.0} s",
                nearest
                    .map(|n| format!(", estimate nearest the true pad at {n:.3} of steps"))
                    .unwrap_or_default(),
                start.elapsed().as_secs_f64()
            );
        })?;
    let body = weights::save_goal_decoder(&net, &meta);
    let (st, _) = write_weights(&a.save, &body, &serde_json::to_string_pretty(&meta)?)?;
    println!(
        "goal decoder for the {} pilot ({} scene, {} preset): held-out mean squared error {:.4}{}; saved {} in {:.0} s",
        a.pilot,
        a.scene.name(),
        a.preset,
        meta.validation_mse,
        meta.validation_nearest
            .map(|n| format!(", nearest the true pad at {n:.3} of steps"))
            .unwrap_or_default(),
        st.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
