//! The paper's simulation experiments: runs of a pilot alone or with a copilot trained
//! online, evaluations with other pilots, rates, and the optimal pilot's training.
//!
//! Contract: every episode is played by [`crate::episode::run_episode`], the step the page
//! uses too; a run is deterministic for its spec.

pub mod speed;

use serde::{Deserialize, Serialize};

use crate::agent::copilot::{Copilot, PilotInput};
use crate::agent::dqn::DqnConfig;
use crate::episode::{EpisodeRecord, episode_seed, run_episode};
use crate::pilots::{NonePilot, PilotError, PilotKind};
use crate::sim::{Env, SceneKind, make_env};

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
            best = Some((score, net.dqn.q.params().to_vec()));
        }
    };
    let mut ep = 0;
    while ep < episodes && net.dqn.env_steps < budget {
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
    let s = spec.scene.spec();
    let mut copilot = spec.copilot.map(|c| {
        Copilot::new(
            s.obs_dim,
            s.actions,
            if c.pilot_input {
                PilotInput::OneHot
            } else {
                PilotInput::None
            },
            DqnConfig::default(),
            spec.seed,
        )
    });
    run_with(spec, copilot.as_mut(), tick)
}

/// [`run`] with a copilot built by the caller (other hyperparameters, a pretrained one).
pub fn run_with(
    spec: &RunSpec,
    mut copilot: Option<&mut Copilot>,
    tick: &(dyn Fn() + Sync),
) -> Result<RunResult, PilotError> {
    let mut env = make_env(spec.scene);
    let mut pilot = spec.pilot.make(spec.scene)?;
    let train = copilot.is_some();
    let alpha = spec.copilot.map_or(0.0, |c| c.alpha);
    let mut records = Vec::with_capacity(spec.episodes as usize);
    for ep in 0..spec.episodes {
        records.push(run_episode(
            env.as_mut(),
            pilot.as_mut(),
            copilot.as_deref_mut(),
            alpha,
            ep,
            episode_seed(spec.seed, ep),
            train,
        ));
        tick();
    }
    let mut evals = Vec::new();
    for &kind in &spec.eval {
        let mut p = kind.make(spec.scene)?;
        // Evaluation episodes use seeds no training episode used.
        let base = spec.seed ^ 0x5eed_e7a1;
        let rs = (0..spec.eval_episodes)
            .map(|ep| {
                let r = run_episode(
                    env.as_mut(),
                    p.as_mut(),
                    copilot.as_deref_mut(),
                    kind.paper_alpha(),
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
