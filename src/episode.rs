//! The one episode step every caller uses: pilot action -> copilot -> scene -> learner.
//!
//! Contract: the caller owns the loop. It asks its pilot (a simulated one, the keyboard, a
//! script) for an action on [`Episode::obs`], hands it to [`Episode::step`] with the copilot
//! (if any) and the alpha to share at, and reads back what happened. The experiments, the
//! page's game, `sa render` and `sa play` all step scenes through here, so they cannot
//! disagree about what a transition is:
//!
//! - a stored transition pairs the next observation with the **next** tick's pilot action
//!   (the pilot's input to the copilot at that state); it waits in `pending` until the next
//!   call brings that action, and a terminal transition, which never bootstraps, is stored at
//!   once with this tick's action;
//! - the learned reward is general + feedback, plus the goal shaping only when the copilot's
//!   input holds the goal (the optimal pilot's training);
//! - transitions are stored in the order they happen, before the next action is chosen, so
//!   epsilon (which counts stored steps) is the same whatever the caller.
//!
//! Training is the caller's: [`run_episode`] trains after the episode (NFQI, one update per
//! step), the page spreads the same updates over frames.

use serde::{Deserialize, Serialize};

use crate::agent::copilot::Copilot;
use crate::pilots::Pilot;
use crate::sim::{Env, Outcome, Step};

/// The seed of episode `ep` of the run seeded `seed`: distinct runs never share episodes.
pub fn episode_seed(seed: u64, ep: u32) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(ep as u64)
}

/// A finished episode's summary, the same for the experiments and the page.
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

/// Every step of an episode, column by column (all columns have the episode's length): what
/// a study keeps of each episode.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Page clock (`performance.now()`, ms) of the frame that ran the step.
    pub t_ms: Vec<f64>,
    /// The observation the step was decided on.
    pub obs: Vec<Vec<f32>>,
    /// The pilot's action (the keys mapped to an action; the no-op when none is held).
    pub pilot: Vec<u8>,
    /// The action executed after control sharing.
    pub action: Vec<u8>,
    pub overrode: Vec<bool>,
    /// Keys held, as bits (see `game::input::Keys::bits`).
    pub keys: Vec<u8>,
    /// The alpha the step was shared at (0 while no key is held).
    pub alpha: Vec<f32>,
}

impl Trajectory {
    pub fn len(&self) -> usize {
        self.action.len()
    }
    pub fn is_empty(&self) -> bool {
        self.action.is_empty()
    }
    pub fn clear(&mut self) {
        *self = Trajectory::default();
    }
    /// Steps whose executed action differs from the step before.
    pub fn action_changes(&self) -> u32 {
        self.action.windows(2).filter(|w| w[0] != w[1]).count() as u32
    }
    /// Every column has `n` entries, or the first that does not is named.
    pub fn check(&self, n: usize) -> Result<(), String> {
        for (name, len) in [
            ("t_ms", self.t_ms.len()),
            ("obs", self.obs.len()),
            ("pilot", self.pilot.len()),
            ("action", self.action.len()),
            ("overrode", self.overrode.len()),
            ("keys", self.keys.len()),
            ("alpha", self.alpha.len()),
        ] {
            if len != n {
                return Err(format!("trajectory column {name} has {len} steps, not {n}"));
            }
        }
        Ok(())
    }
}

/// The copilot's part in a step: who it is, the alpha to share at, and whether it learns
/// (explores and stores the transition) or only acts greedily.
pub struct Assist<'a> {
    pub copilot: &'a mut Copilot,
    pub alpha: f32,
    pub learn: bool,
}

/// What one tick did.
#[derive(Clone, Debug, PartialEq)]
pub struct Tick {
    pub pilot: usize,
    /// The executed action (the pilot's when no copilot assists).
    pub action: usize,
    /// The alpha the tick was shared at (0 without a copilot).
    pub alpha: f32,
    pub overrode: bool,
    pub step: Step,
}

/// A transition waiting for the next tick's pilot action.
struct Pending {
    input: Vec<f32>,
    action: usize,
    reward: f32,
    next_obs: Vec<f32>,
}

/// One running episode: its observation, its sums, and the transition in flight.
pub struct Episode {
    pub index: u32,
    pub seed: u64,
    obs: Vec<f32>,
    general: f64,
    feedback: f64,
    shaping: f64,
    overrides: u32,
    outcome: Option<Outcome>,
    pending: Option<Pending>,
}

impl Episode {
    /// Resets the scene with `seed` and starts counting. (The caller resets its own pilot.)
    pub fn begin(env: &mut dyn Env, index: u32, seed: u64) -> Episode {
        Episode {
            index,
            seed,
            obs: env.reset(seed),
            general: 0.0,
            feedback: 0.0,
            shaping: 0.0,
            overrides: 0,
            outcome: None,
            pending: None,
        }
    }

    /// The observation the next action is decided on.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }

    pub fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }

    /// One tick: the copilot (if any) turns the pilot's action into the executed one, the
    /// scene steps, and a learning copilot stores the transition (see the module contract).
    pub fn step(&mut self, env: &mut dyn Env, pilot: usize, assist: Option<Assist<'_>>) -> Tick {
        let goal = env.goal();
        let (action, alpha, copilot) = match assist {
            Some(Assist {
                copilot,
                alpha,
                learn,
            }) => {
                if let Some(p) = self.pending.take() {
                    let next = copilot.input(&p.next_obs, pilot, &goal);
                    copilot.record(p.input, p.action, p.reward, next, false);
                }
                let input = copilot.input(&self.obs, pilot, &goal);
                let action = if learn {
                    copilot.act(&input, pilot, alpha)
                } else {
                    copilot.act_greedy(&input, pilot, alpha)
                };
                (action, alpha, learn.then_some((copilot, input)))
            }
            None => (pilot, 0.0, None),
        };
        let step = env.step(action);
        self.general += f64::from(step.reward.general);
        self.feedback += f64::from(step.reward.feedback);
        self.shaping += f64::from(step.reward.goal_shaping);
        let overrode = action != pilot;
        self.overrides += u32::from(overrode);
        if let Some((copilot, input)) = copilot {
            let reward = step.reward.general
                + step.reward.feedback
                + if copilot.input_mode.sees_goal() {
                    step.reward.goal_shaping
                } else {
                    0.0
                };
            if step.outcome.is_some() {
                // Terminal transitions do not bootstrap; any embedding will do.
                let next = copilot.input(&step.obs, pilot, &env.goal());
                copilot.record(input, action, reward, next, true);
            } else {
                self.pending = Some(Pending {
                    input,
                    action,
                    reward,
                    next_obs: step.obs.clone(),
                });
            }
        }
        self.obs.clone_from(&step.obs);
        self.outcome = step.outcome;
        Tick {
            pilot,
            action,
            alpha,
            overrode,
            step,
        }
    }

    /// The summary of the finished episode (`None` while it runs). `loss` is the caller's,
    /// from the training it ran afterwards.
    pub fn record(&self, env: &dyn Env, loss: Option<f32>) -> Option<EpisodeRecord> {
        let outcome = self.outcome?;
        Some(EpisodeRecord {
            episode: self.index,
            seed: self.seed,
            outcome,
            success: outcome == Outcome::Success,
            crash: outcome.is_crash(),
            steps: env.steps(),
            return_general: self.general,
            return_feedback: self.feedback,
            return_goal_shaping: self.shaping,
            overrides: self.overrides,
            loss,
        })
    }
}

/// Plays one episode from `seed` with a simulated pilot: without a copilot the pilot's
/// actions are executed; with one, shared at `alpha` (and with `train`, the copilot explores,
/// stores the transitions and trains at the end, one update per step).
pub fn run_episode(
    env: &mut dyn Env,
    pilot: &mut dyn Pilot,
    mut copilot: Option<&mut Copilot>,
    alpha: f32,
    episode: u32,
    seed: u64,
    train: bool,
) -> EpisodeRecord {
    let space = env.action_space();
    let mut ep = Episode::begin(env, episode, seed);
    pilot.reset(seed);
    while ep.outcome().is_none() {
        let p = pilot.act(ep.obs(), &env.goal(), space);
        let assist = copilot.as_deref_mut().map(|copilot| Assist {
            copilot,
            alpha,
            learn: train,
        });
        ep.step(env, p, assist);
    }
    let loss = match (train, copilot) {
        (true, Some(c)) => c.train_after_episode(env.steps() as usize),
        _ => None,
    };
    ep.record(env, loss)
        .expect("the loop ran to the episode's end")
}

/// Replays a recorded episode from its seed and executed actions through the same step.
/// `Ok(outcome)` (the scene's; `None` if the record ends before the episode does) when every
/// recorded observation comes back bit for bit, `Err(i)` at the first step whose recorded
/// observation differs. `on_step` sees the scene after the reset and after every step.
pub fn replay(
    env: &mut dyn Env,
    seed: u64,
    t: &Trajectory,
    mut on_step: impl FnMut(&dyn Env),
) -> Result<Option<Outcome>, usize> {
    let mut ep = Episode::begin(env, 0, seed);
    on_step(env);
    for (i, &a) in t.action.iter().enumerate() {
        if t.obs.get(i).map(Vec::as_slice) != Some(ep.obs()) {
            return Err(i);
        }
        ep.step(env, usize::from(a), None);
        on_step(env);
    }
    Ok(ep.outcome())
}
