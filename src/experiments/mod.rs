//! Episodes of pilot, copilot and scene, for the experiments and the page alike.
//!
//! Contract: data flows one way, observation -> pilot action -> copilot -> scene step; the
//! copilot learns from the general and feedback rewards only (the goal shaping only when its
//! input holds the goal, as the optimal pilot's does), and trains after the episode (NFQI)
//! when asked to.

pub mod speed;
pub mod stats;

use serde::{Deserialize, Serialize};

use crate::agent::copilot::{Copilot, PilotInput};
use crate::agent::dqn::DqnConfig;
use crate::pilots::{NonePilot, Pilot, PilotError, PilotKind};
use crate::sim::{Env, Outcome, SceneKind, make_env};

/// The seed of episode `ep` of the run seeded `seed`: distinct runs never share episodes.
pub fn episode_seed(seed: u64, ep: u32) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(ep as u64)
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EpisodeRecord {
    pub episode: u32,
    pub seed: u64,
    pub outcome: Outcome,
    pub success: bool,
    pub crash: bool,
    pub steps: u32,
    /// Return split as the scene splits it.
    pub return_general: f64,
    pub return_feedback: f64,
    pub return_goal_shaping: f64,
    /// Ticks where the executed action differed from the pilot's.
    pub overrides: u32,
    /// Mean training loss after the episode, if the copilot trained.
    pub loss: Option<f32>,
}

/// Plays one episode from `seed`. Without a copilot the pilot's actions are executed; with
/// one, the copilot's (and with `train`, the copilot stores the transitions and trains at
/// the end).
pub fn run_episode(
    env: &mut dyn Env,
    pilot: &mut dyn Pilot,
    mut copilot: Option<&mut Copilot>,
    episode: u32,
    seed: u64,
    train: bool,
) -> EpisodeRecord {
    let space = env.action_space();
    let mut obs = env.reset(seed);
    pilot.reset(seed);
    let (mut general, mut feedback, mut shaping) = (0.0f64, 0.0f64, 0.0f64);
    let mut overrides = 0;
    // The pilot is asked once per tick; its answer for the next observation is also what
    // the copilot's stored transition pairs with that observation.
    let mut pilot_action = pilot.act(&obs, &env.goal(), space);
    let outcome = loop {
        let (action, input) = match copilot.as_deref_mut() {
            Some(c) => {
                let input = c.input(&obs, pilot_action, &env.goal());
                let action = if train {
                    c.act(&input, pilot_action).0
                } else {
                    c.act_greedy(&input, pilot_action)
                };
                (action, Some(input))
            }
            None => (pilot_action, None),
        };
        overrides += u32::from(action != pilot_action);
        let step = env.step(action);
        general += step.reward.general as f64;
        feedback += step.reward.feedback as f64;
        shaping += step.reward.goal_shaping as f64;
        let next_pilot = if step.outcome.is_some() {
            // Terminal transitions do not bootstrap; any embedding will do.
            pilot_action
        } else {
            pilot.act(&step.obs, &env.goal(), space)
        };
        if train && let (Some(c), Some(input)) = (copilot.as_deref_mut(), input) {
            let next = c.input(&step.obs, next_pilot, &env.goal());
            c.record(
                input,
                action,
                step.reward.general
                    + step.reward.feedback
                    + if c.input_mode.sees_goal() {
                        step.reward.goal_shaping
                    } else {
                        0.0
                    },
                next,
                step.outcome.is_some(),
            );
        }
        pilot_action = next_pilot;
        obs = step.obs;
        if let Some(o) = step.outcome {
            break o;
        }
    };
    let loss = match (train, copilot) {
        (true, Some(c)) => c.train_after_episode(env.steps() as usize),
        _ => None,
    };
    EpisodeRecord {
        episode,
        seed,
        outcome,
        success: outcome == Outcome::Success,
        crash: outcome.is_crash(),
        steps: env.steps(),
        return_general: general,
        return_feedback: feedback,
        return_goal_shaping: shaping,
        overrides,
        loss,
    }
}

/// Trains the optimal pilot: a DQN on `[observation; goal]` with the goal's distance shaping,
/// exploring epsilon-greedily (alpha 0, the no-op pilot's input is ignored), until
/// `episodes` episodes or the configuration's step budget, whichever comes first.
///
/// A DQN's greedy policy swings from one checkpoint to the next, so every `select.every`
/// episodes the greedy policy is scored on `select.episodes` held-out seeds (success minus
/// crash) and the best network seen is the one returned.
pub fn train_optimal_pilot(
    scene: SceneKind,
    episodes: u32,
    seed: u64,
    cfg: DqnConfig,
    select: Selection,
    mut on_episode: impl FnMut(&EpisodeRecord),
    mut on_check: impl FnMut(u32, Rates),
) -> Copilot {
    let mut env = make_env(scene);
    let budget = cfg.total_steps;
    let mut net = Copilot::new(
        env.obs_dim(),
        env.action_space(),
        PilotInput::Goal {
            dim: env.goal_dim(),
        },
        0.0,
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
            best = Some((score, net.dqn.q.params().to_vec()));
        }
    };
    let mut ep = 0;
    while ep < episodes && net.dqn.env_steps < budget {
        let r = run_episode(
            env.as_mut(),
            &mut NonePilot { noop },
            Some(&mut net),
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
        net.dqn.q.params_mut().copy_from_slice(&params);
        net.dqn.target.params_mut().copy_from_slice(&params);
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
    pub pilot: PilotKind,
    /// `None`: the pilot alone.
    pub copilot: Option<CopilotSpec>,
    pub episodes: u32,
    pub seed: u64,
    /// After training, this many episodes with each of these pilots at their own alpha.
    pub eval: Vec<PilotKind>,
    pub eval_episodes: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CopilotSpec {
    pub alpha: f32,
    /// Whether the network sees the pilot's action (false: the solo copilot).
    pub pilot_input: bool,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunResult {
    pub spec: RunSpec,
    pub records: Vec<EpisodeRecord>,
    pub evals: Vec<(PilotKind, Vec<EpisodeRecord>)>,
}

impl RunSpec {
    /// A short unique name for files: `laggy-copilot-a0.80-seed3`.
    pub fn name(&self) -> String {
        let mode = match self.copilot {
            None => "solo".to_string(),
            Some(c) if !c.pilot_input => format!("solo-copilot-a{:.2}", c.alpha),
            Some(c) => format!("copilot-a{:.2}", c.alpha),
        };
        format!("{}-{mode}-seed{}", self.pilot, self.seed)
    }
}

/// Plays a run; `tick` is called after every episode (training and evaluation alike), for
/// progress display. Deterministic for a spec.
pub fn run(spec: &RunSpec, tick: &(dyn Fn() + Sync)) -> Result<RunResult, PilotError> {
    let mut env = make_env(spec.scene);
    let mut pilot = spec.pilot.make(spec.scene)?;
    let mut copilot = spec.copilot.map(|c| {
        Copilot::new(
            env.obs_dim(),
            env.action_space(),
            if c.pilot_input {
                PilotInput::OneHot
            } else {
                PilotInput::None
            },
            c.alpha,
            DqnConfig::default(),
            spec.seed,
        )
    });
    let train = copilot.is_some();
    let mut records = Vec::with_capacity(spec.episodes as usize);
    for ep in 0..spec.episodes {
        records.push(run_episode(
            env.as_mut(),
            pilot.as_mut(),
            copilot.as_mut(),
            ep,
            episode_seed(spec.seed, ep),
            train,
        ));
        tick();
    }
    let mut evals = Vec::new();
    for &kind in &spec.eval {
        let mut p = kind.make(spec.scene)?;
        if let Some(c) = copilot.as_mut() {
            c.alpha = kind.paper_alpha();
        }
        // Evaluation episodes use seeds no training episode used.
        let base = spec.seed ^ 0x5eed_e7a1;
        let rs = (0..spec.eval_episodes)
            .map(|ep| {
                let r = run_episode(
                    env.as_mut(),
                    p.as_mut(),
                    copilot.as_mut(),
                    ep,
                    episode_seed(base, ep),
                    false,
                );
                tick();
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
