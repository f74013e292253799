//! The paper's simulation experiments: runs of a pilot alone or with a copilot trained
//! online, evaluations with other pilots, rates, and the optimal pilot's training.
//!
//! Contract: every episode is played by [`sa_episode::episode::run_episode`], the step the page
//! uses too; a run is deterministic for its spec.

pub mod assistance;
pub mod cell;
pub mod diffusion;
#[cfg(not(target_arch = "wasm32"))]
pub mod files;
#[cfg(not(target_arch = "wasm32"))]
pub mod goal_decoder;
#[cfg(not(target_arch = "wasm32"))]
pub mod output;
pub mod plan;
pub mod play;
pub mod speed;
#[cfg(not(target_arch = "wasm32"))]
pub mod store;
pub mod tables;

use serde::{Deserialize, Serialize};

use sa_agent::copilot::{Copilot, PilotInput};
use sa_agent::dqn::DqnConfig;
use sa_agent::sharing::SharingRule;
use sa_episode::episode::{EpisodeRecord, Play, episode_seed, run_episode, run_episode_as};
use sa_episode::pilots::decoding::{
    CopilotPlan, DecoderKind, DecodingError, assisted_copilot, share_by,
};
use sa_episode::pilots::{NonePilot, PilotCalls, PilotError, PilotKind};
use sa_sim::{Env, EnvConfig, Preset, SceneKind};

/// Trains the optimal pilot: a DQN on `[observation; goal]` with the goal's distance shaping,
/// exploring epsilon-greedily (alpha 0, the no-op pilot's input is ignored), until
/// `episodes` episodes or the configuration's step budget, whichever comes first.
///
/// A DQN's greedy policy swings from one checkpoint to the next, so every `select.every`
/// episodes the greedy policy is scored on `select.episodes` held-out seeds (success minus
/// crash) and the best network seen is the one returned.
#[allow(clippy::too_many_arguments)]
pub fn train_optimal_pilot(
    scene: SceneKind,
    preset: Preset,
    episodes: u32,
    seed: u64,
    cfg: DqnConfig,
    select: Selection,
    mut on_episode: impl FnMut(&EpisodeRecord),
    mut on_check: impl FnMut(u32, Rates),
) -> Copilot {
    let mut env = EnvConfig::new(scene)
        .preset(preset)
        .build()
        .expect("a scene's defaults build");
    let budget = cfg.total_steps;
    let mut net = Copilot::new(
        env.obs_dim(),
        env.action_space(),
        PilotInput::Goal {
            dim: env.goal_dim(),
        },
        cfg,
        seed,
    );
    let noop = env.noop_action();
    let mut best: Option<(f64, Vec<f32>)> = None;
    let mut check = |net: &mut Copilot, env: &mut dyn Env, ep: u32| {
        let held_out = seed ^ 0xc0ff_ee00;
        let recs: Vec<EpisodeRecord> = (0..select.episodes)
            .map(|k| {
                let mut none = NonePilot { noop };
                run_episode(
                    env,
                    &mut none,
                    Some(net),
                    0.0,
                    k,
                    episode_seed(held_out, k),
                    false,
                )
            })
            .collect();
        let rates = Rates::of(&recs);
        on_check(ep, rates);
        let score = rates.success - rates.crash;
        if best.as_ref().is_none_or(|(b, _)| score > *b) {
            best = Some((score, net.q_params().to_vec()));
        }
    };
    let mut ep = 0;
    while ep < episodes && net.env_steps() < budget {
        let r = run_episode(
            env.as_mut(),
            &mut NonePilot { noop },
            Some(&mut net),
            0.0,
            ep,
            episode_seed(seed, ep),
            true,
        );
        on_episode(&r);
        ep += 1;
        if select.every > 0 && ep % select.every == 0 {
            check(&mut net, env.as_mut(), ep);
        }
    }
    if select.every > 0 {
        check(&mut net, env.as_mut(), ep);
    }
    if let Some((_, params)) = best {
        net.return_to(&params);
    }
    net
}

/// How the optimal pilot's checkpoint is chosen: `every` 0 keeps the last one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Selection {
    pub every: u32,
    pub episodes: u32,
}

/// One run of an experiment: a pilot alone, or a pilot with a copilot trained online from a
/// fresh network, then optionally evaluated (no learning) with other pilots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    pub scene: SceneKind,
    /// The scene's rules, the pilots' and the learner's (see [`Preset`]).
    #[serde(default)]
    pub preset: Preset,
    pub pilot: PilotKind,
    /// `None`: the pilot alone.
    pub copilot: Option<CopilotSpec>,
    /// Episodes at most; with `steps`, the run also ends at the first episode end at or past
    /// that many environment steps (the authors' 500,000).
    pub episodes: u32,
    #[serde(default)]
    pub steps: Option<u64>,
    pub seed: u64,
    /// A solo run whose pilot is asked twice per step, as the assisted runs of the authors'
    /// harness ask it (see [`PilotCalls::TwicePerStep`]).
    #[serde(default)]
    pub solo_asked_twice: bool,
    /// After training, this many episodes with each of these pilots at their own alpha.
    pub eval: Vec<PilotKind>,
    pub eval_episodes: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CopilotSpec {
    pub alpha: f32,
    /// Whether the network sees the pilot's action (false: the solo copilot).
    pub pilot_input: bool,
    /// What it sees of the pilot, when it does (the raw one-hot unless a decoder is named).
    #[serde(default)]
    pub plan: CopilotPlan,
    /// Whether it learns during the run (false: a warm start measured as it is).
    #[serde(default = "yes")]
    pub learn: bool,
}

fn yes() -> bool {
    true
}

impl CopilotSpec {
    /// The same copilot sharing control by `rule`; intervention reads no alpha, so its runs
    /// record none (0).
    pub fn shared_by(mut self, rule: SharingRule) -> Self {
        self.plan.sharing = Some(rule);
        if !rule.takes_alpha() {
            self.alpha = 0.0;
        }
        self
    }

    /// The paper's copilot: the raw action embedding, trained from scratch.
    pub fn raw(alpha: f32) -> Self {
        CopilotSpec {
            alpha,
            pilot_input: true,
            plan: CopilotPlan::default(),
            learn: true,
        }
    }
}

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Pilot(#[from] PilotError),
    #[error(transparent)]
    Decoding(#[from] DecodingError),
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunResult {
    pub spec: RunSpec,
    pub records: Vec<EpisodeRecord>,
    pub evals: Vec<(PilotKind, Vec<EpisodeRecord>)>,
}

impl RunSpec {
    /// `episodes` episodes of `pilot` (with `copilot`, if any) from `seed`, with no step
    /// budget and no evaluation: what a caller outside the experiments' plans runs.
    pub fn episodes(
        scene: SceneKind,
        preset: Preset,
        pilot: PilotKind,
        copilot: Option<CopilotSpec>,
        episodes: u32,
        seed: u64,
    ) -> RunSpec {
        RunSpec {
            scene,
            preset,
            pilot,
            copilot,
            episodes,
            steps: None,
            seed,
            solo_asked_twice: false,
            eval: vec![],
            eval_episodes: 0,
        }
    }

    /// A short unique name for files: `laggy-copilot-a0.80-seed3`.
    pub fn name(&self) -> String {
        let mode = match self.copilot {
            None => "solo".to_string(),
            Some(c) if !c.pilot_input => format!("solo-copilot-a{:.2}", c.alpha),
            Some(c) => {
                let decoder = match c.plan.decoder {
                    DecoderKind::Raw => String::new(),
                    DecoderKind::Bayes => format!("-bayes{}", c.plan.beta),
                    DecoderKind::Lstm => "-lstm".into(),
                };
                let warm = if c.plan.warm_start { "-warm" } else { "" };
                let unshaped = match c.plan.decoder {
                    DecoderKind::Bayes if !c.plan.decoded_shaping => "-unshaped",
                    _ => "",
                };
                let frozen = if c.learn { "" } else { "-frozen" };
                match c.plan.sharing {
                    // Intervention takes no alpha; its name says which variant.
                    Some(r) if !r.takes_alpha() => {
                        format!("copilot-{r}{decoder}{warm}{unshaped}{frozen}")
                    }
                    Some(r) if r != SharingRule::of(self.preset) => format!(
                        "copilot-a{:.2}-{r}{decoder}{warm}{unshaped}{frozen}",
                        c.alpha
                    ),
                    _ => format!("copilot-a{:.2}{decoder}{warm}{unshaped}{frozen}", c.alpha),
                }
            }
        };
        let budget = match self.steps {
            Some(n) if n % 1000 == 0 => format!("-{}ksteps", n / 1000),
            Some(n) => format!("-{n}steps"),
            None => String::new(),
        };
        let preset = match self.preset {
            Preset::Paper => String::new(),
            p => format!("{p}-"),
        };
        let mode = if self.solo_asked_twice {
            format!("{mode}-asked-twice")
        } else {
            mode
        };
        format!("{preset}{}-{mode}{budget}-seed{}", self.pilot, self.seed)
    }
}

/// The learner's hyperparameters for a run's copilot: the fine-tuning ones for a warm start,
/// else the preset's. Saved with each run's records (its provenance).
pub fn learner_config(spec: &RunSpec) -> DqnConfig {
    match spec.copilot {
        Some(c) if c.plan.warm_start => DqnConfig::fine_tuning(),
        _ => DqnConfig::for_preset(spec.preset),
    }
}

/// Plays a run; `tick` is called after every episode (training and evaluation alike), for
/// progress display. Deterministic for a spec.
pub fn run(spec: &RunSpec, tick: &(dyn Fn() + Sync)) -> Result<RunResult, RunError> {
    let mut copilot = copilot_for(spec, learner_config(spec))?;
    Ok(run_with(spec, copilot.as_mut(), &mut |_, _| tick())?)
}

/// A run's copilot with the learner `cfg` (the run's own is [`learner_config`]; `sa
/// train-copilot` passes it with its flags applied): the solo copilot when it does not see
/// the pilot, else the plan's (`assisted_copilot`), sharing control by the plan's rule or
/// the preset's. `None` for a pilot alone.
pub fn copilot_for(spec: &RunSpec, cfg: DqnConfig) -> Result<Option<Copilot>, RunError> {
    let s = spec.scene.spec();
    Ok(match spec.copilot {
        None => None,
        Some(c) if !c.pilot_input => Some(share_by(
            Copilot::new(s.obs_dim, s.actions, PilotInput::None, cfg, spec.seed),
            spec.scene,
            spec.preset,
            c.plan.sharing.unwrap_or(SharingRule::of(spec.preset)),
        )),
        Some(c) => Some(assisted_copilot(
            spec.scene,
            spec.preset,
            c.plan,
            cfg,
            spec.seed,
        )?),
    })
}

/// What a run's caller sees after each episode: its record, and after a training episode the
/// copilot as that episode's training left it (for diagnostics between episodes; an
/// evaluation episode passes none).
pub type OnEpisode<'a> = dyn FnMut(&EpisodeRecord, Option<&mut Copilot>) + 'a;

/// [`run`] with a copilot built by the caller (other hyperparameters, a pretrained one), and
/// `on_episode` called after every episode.
pub fn run_with(
    spec: &RunSpec,
    mut copilot: Option<&mut Copilot>,
    on_episode: &mut OnEpisode,
) -> Result<RunResult, PilotError> {
    let mut env = EnvConfig::new(spec.scene)
        .preset(spec.preset)
        .build()
        .expect("a scene's defaults build");
    let mut pilot = spec.pilot.make_for(spec.scene, spec.preset)?;
    let calls = if spec.solo_asked_twice {
        PilotCalls::TwicePerStep
    } else {
        PilotCalls::of(spec.preset)
    };
    let train = Play {
        alpha: spec.copilot.map_or(0.0, |c| c.alpha),
        train: copilot.is_some() && spec.copilot.is_none_or(|c| c.learn),
        calls,
    };
    let mut records = Vec::with_capacity(spec.episodes.min(100_000) as usize);
    let mut steps = 0u64;
    for ep in 0..spec.episodes {
        if spec.steps.is_some_and(|n| steps >= n) {
            break;
        }
        let r = run_episode_as(
            env.as_mut(),
            pilot.as_mut(),
            copilot.as_deref_mut(),
            train,
            ep,
            episode_seed(spec.seed, ep),
        );
        steps += u64::from(r.steps);
        on_episode(&r, copilot.as_deref_mut());
        records.push(r);
    }
    let mut evals = Vec::new();
    for &kind in &spec.eval {
        let mut p = kind.make_for(spec.scene, spec.preset)?;
        // Evaluation episodes use seeds no training episode used.
        let base = spec.seed ^ 0x5eed_e7a1;
        let rs = (0..spec.eval_episodes)
            .map(|ep| {
                let play = Play {
                    alpha: kind.paper_alpha(),
                    train: false,
                    calls,
                };
                let r = run_episode_as(
                    env.as_mut(),
                    p.as_mut(),
                    copilot.as_deref_mut(),
                    play,
                    ep,
                    episode_seed(base, ep),
                );
                on_episode(&r, None);
                r
            })
            .collect();
        evals.push((kind, rs));
    }
    Ok(RunResult {
        spec: spec.clone(),
        records,
        evals,
    })
}

/// Success and crash rates and mean return (general + feedback) over records.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rates {
    pub success: f64,
    pub crash: f64,
    pub reward: f64,
    pub episodes: usize,
}

impl Rates {
    pub fn of(records: &[EpisodeRecord]) -> Rates {
        let n = records.len().max(1) as f64;
        Rates {
            success: records.iter().filter(|r| r.success).count() as f64 / n,
            crash: records.iter().filter(|r| r.crash).count() as f64 / n,
            reward: records
                .iter()
                .map(|r| r.return_general + r.return_feedback)
                .sum::<f64>()
                / n,
            episodes: records.len(),
        }
    }
}

/// Intervention's rate over records: the share of their steps where the copilot's action
/// ran instead of the pilot's (IDA's autonomy measure).
pub fn intervention_rate(records: &[EpisodeRecord]) -> f64 {
    let steps: u64 = records.iter().map(|e| u64::from(e.steps)).sum();
    let over: u64 = records.iter().map(|e| u64::from(e.overrides)).sum();
    over as f64 / steps.max(1) as f64
}

/// The authors' statistic (reference section 7): the runs' per-episode returns averaged
/// over seeds episode by episode (first `horizon` episodes, cut to the shortest run), the
/// full `window`-episode stretch with the highest mean return, and the rates there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BestWindow {
    /// The window's last episode, counted from 1 (the paper's "training episodes").
    pub end: usize,
    pub window: usize,
    /// Mean over seeds, and standard error over seeds, of the rates in that window.
    pub success: f64,
    pub success_se: f64,
    pub crash: f64,
    pub crash_se: f64,
    pub reward: f64,
}

impl BestWindow {
    /// `None` when there is no run or the shortest one is shorter than the window.
    pub fn of(runs: &[&[EpisodeRecord]], window: usize, horizon: usize) -> Option<BestWindow> {
        let n = runs.iter().map(|r| r.len()).min()?.min(horizon);
        let per_episode: Vec<f64> = (0..n)
            .map(|i| {
                runs.iter()
                    .map(|r| r[i].return_general + r[i].return_feedback)
                    .sum::<f64>()
                    / runs.len() as f64
            })
            .collect();
        let (start, reward) = sa_stats::best_window(&per_episode, window)?;
        let per_seed = |f: fn(&EpisodeRecord) -> bool| -> Vec<f64> {
            runs.iter()
                .map(|r| {
                    r[start..start + window].iter().filter(|e| f(e)).count() as f64 / window as f64
                })
                .collect()
        };
        let (s, c) = (per_seed(|e| e.success), per_seed(|e| e.crash));
        Some(BestWindow {
            end: start + window,
            window,
            success: sa_stats::mean(&s),
            success_se: sa_stats::std_err(&s),
            crash: sa_stats::mean(&c),
            crash_se: sa_stats::std_err(&c),
            reward,
        })
    }
}

/// The authors' window and horizon.
pub const BEST_WINDOW: usize = 100;
pub const BEST_WINDOW_HORIZON: usize = 800;
