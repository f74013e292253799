//! The scenes and the one small interface they share.
//!
//! Contract:
//! - `reset(seed)` draws everything random for the episode from a portable generator seeded
//!   with `seed` (and nothing else), so the same seed and the same actions give a
//!   bit-identical trajectory on every platform, native and wasm32 alike.
//! - `step(action)` advances one fixed tick and returns the copilot's observation, the reward
//!   split into its general (known, dense) and feedback (terminal, user-dependent) parts, and
//!   the terminal outcome if the episode ended on this tick.
//! - The private information (the lander's pad, the quadrotor's target object) is never in the
//!   observation; pilots read it through [`Env::goal`].
//! - Rendering reads a scene through [`Env::view`], which never mutates it.
//!
//! No clocks, no global RNG, no platform code lives under this module.

pub mod action;
pub mod camera;
mod env_config;
pub mod error;
pub mod hash;
pub mod jsonl_driver;
pub mod lander;
pub mod preset;
pub mod quadrotor;
pub mod rng;

pub use action::{ActionDim, ActionSpace};
pub use env_config::{EnvConfig, EnvConfigError};
pub use lander::{Lander, LanderConfig, LanderTask, LanderView, LandingRule, Throttle, Wind};
pub use preset::Preset;
pub use quadrotor::{Quadrotor, QuadrotorConfig, QuadrotorView};

use serde::{Deserialize, Serialize};

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Landed at the goal (the pad between the flags; the pad facing the target object).
    Success,
    /// Hit the ground with the body (lander hull; quadrotor off the pad).
    Crash,
    /// Left the allowed region.
    OutOfBounds,
    /// Came to rest safely, but not at the user's goal.
    LandedOffTarget,
    /// Ran out of time without landing.
    Timeout,
}

impl Outcome {
    pub const ALL: [Outcome; 5] = [
        Outcome::Success,
        Outcome::Crash,
        Outcome::OutOfBounds,
        Outcome::LandedOffTarget,
        Outcome::Timeout,
    ];

    /// The paper counts leaving the screen as a crash; so do our success/crash tables.
    pub fn is_crash(self) -> bool {
        matches!(self, Outcome::Crash | Outcome::OutOfBounds)
    }

    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Crash => "crash",
            Outcome::OutOfBounds => "out_of_bounds",
            Outcome::LandedOffTarget => "landed_off_target",
            Outcome::Timeout => "timeout",
        }
    }
}

/// One tick's reward, kept in parts because the copilot may only learn from some of them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Reward {
    /// Known to the copilot at every step: shaping that does not depend on the user's goal
    /// (speed, tilt, leg contact, fuel) for the lander; progress toward the visible pad for
    /// the quadrotor.
    pub general: f32,
    /// Terminal, user-dependent: +100 for reaching the goal, -100 for a crash or leaving.
    pub feedback: f32,
    /// Shaping that needs the private goal (the lander's distance-to-pad term). Only the
    /// optimal pilot, which knows the goal, trains on it; Gymnasium's return is the sum of
    /// all three parts.
    pub goal_shaping: f32,
}

impl Reward {
    pub fn total(&self) -> f32 {
        self.general + self.feedback + self.goal_shaping
    }
}

/// What one tick returns.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub obs: Vec<f32>,
    pub reward: Reward,
    /// `Some` on the tick the episode ended; stepping a finished episode is a no-op that
    /// returns the same outcome again with zero reward.
    pub outcome: Option<Outcome>,
}

/// Which scene, for files and the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneKind {
    Lander,
    Quadrotor,
}

impl SceneKind {
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Lander => "lander",
            SceneKind::Quadrotor => "quadrotor",
        }
    }
}

/// A scene name no scene has.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown scene '{0}': expected 'lander' or 'quadrotor'")]
pub struct UnknownScene(pub String);

impl std::str::FromStr for SceneKind {
    type Err = UnknownScene;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "lander" => Ok(SceneKind::Lander),
            "quadrotor" | "quad" => Ok(SceneKind::Quadrotor),
            other => Err(UnknownScene(other.to_string())),
        }
    }
}

/// A read-only snapshot of a scene for drawing.
#[derive(Clone, Debug, PartialEq)]
pub enum SceneView {
    Lander(LanderView),
    Quadrotor(QuadrotorView),
}

/// What a scene is, before any instance exists: sizes, actions and rate. Callers that need
/// only these (a copilot's shape, a key mapping, a loader's checks) read them here instead of
/// building a scene.
#[derive(Debug, PartialEq)]
pub struct SceneSpec {
    pub kind: SceneKind,
    /// Length of the copilot's observation (the private goal excluded).
    pub obs_dim: usize,
    /// Length of [`Env::goal`].
    pub goal_dim: usize,
    /// The discrete actions, factored into named dimensions.
    pub actions: &'static ActionSpace,
    /// The action that does nothing (the "none" pilot's only action).
    pub noop: usize,
    /// Ticks per simulated second.
    pub fps: u32,
    /// The episode time limit in ticks unless a config sets another (Gymnasium's
    /// `max_episode_steps` for the registered ids).
    pub max_steps: u32,
    /// `[low, high]` of each observation component, for Gymnasium's `Box` spaces: what a
    /// running episode can show (infinite where nothing bounds it); a test rolls every scene
    /// out at random and checks that no observation leaves them.
    pub obs_bounds: &'static [[f32; 2]],
}

impl SceneKind {
    /// The scene's description with its default task (the paper's for the lander).
    pub fn spec(self) -> &'static SceneSpec {
        match self {
            SceneKind::Lander => &lander::PAPER_SPEC,
            SceneKind::Quadrotor => &quadrotor::SPEC,
        }
    }

    /// Every goal the pilot could have at this observation, in [`Env::goal`]'s layout: the
    /// lander's nine pad places (chunk k of 1..=9 is k / 5 - 1 of the half-width, the same at
    /// every state), the quadrotor's four objects as bearings from where the drone is now
    /// (its goal is relative, so the set moves with it). What a goal-agnostic rule weighs
    /// (intervention assistance, the Bayesian decoder).
    pub fn goal_candidates(self, obs: &[f32]) -> Vec<Vec<f32>> {
        match self {
            SceneKind::Lander => (1..=9).map(|k| vec![k as f32 / 5.0 - 1.0]).collect(),
            SceneKind::Quadrotor => quadrotor::OBJECTS
                .iter()
                .map(|(_, o)| {
                    let b = libm::atan2f(o[1] - obs[1], o[0] - obs[0]);
                    vec![libm::cosf(b), libm::sinf(b)]
                })
                .collect(),
        }
    }
}

/// The environment interface both scenes implement. Object safe, so the caller (CLI, page,
/// study) can hold a `Box<dyn Env>` chosen at run time.
pub trait Env {
    /// This instance's description (the lander's Gymnasium task has its own).
    fn spec(&self) -> &'static SceneSpec;
    fn kind(&self) -> SceneKind {
        self.spec().kind
    }
    fn action_space(&self) -> &'static ActionSpace {
        self.spec().actions
    }
    fn obs_dim(&self) -> usize {
        self.spec().obs_dim
    }
    fn goal_dim(&self) -> usize {
        self.spec().goal_dim
    }
    fn noop_action(&self) -> usize {
        self.spec().noop
    }
    fn fps(&self) -> u32 {
        self.spec().fps
    }
    /// Start a new episode; everything random in it comes from `seed`.
    fn reset(&mut self, seed: u64) -> Vec<f32>;
    /// Advance one tick. `action` must be below `action_space().len()`; an out-of-range
    /// action is treated as the no-op (the driver rejects it before it gets here).
    fn step(&mut self, action: usize) -> Step;
    /// Whether the scene takes Gymnasium's continuous engine command ([`Env::step_throttle`]):
    /// the lander does, the quadrotor does not.
    fn steps_throttle(&self) -> bool {
        false
    }
    /// Advance one tick on a continuous engine command (see [`Throttle`]). A scene that
    /// [does not take one](Env::steps_throttle) runs its no-op; the Gymnasium layer refuses
    /// such a scene before it gets here.
    fn step_throttle(&mut self, _: Throttle) -> Step {
        self.step(self.noop_action())
    }
    /// The current observation, as the last `reset`/`step` returned it.
    fn observe(&self) -> Vec<f32>;
    /// The private information pilots may use: lander `[pad centre x, normalised]`; quadrotor
    /// `[cos, sin]` of the bearing from the drone to the target object.
    fn goal(&self) -> Vec<f32>;
    /// The goal's shaping potential at an observation for a goal of [`Env::goal`]'s layout,
    /// whichever goal that is: a step's `goal_shaping` is its difference for the true goal.
    /// A goal decoder's copilot shapes its reward with it for the goal it believes in.
    /// `None` where the scene's goal has no such potential.
    fn goal_potential(&self, _obs: &[f32], _goal: &[f32]) -> Option<f32> {
        None
    }
    /// Ticks since reset.
    fn steps(&self) -> u32;
    fn outcome(&self) -> Option<Outcome>;
    fn view(&self) -> SceneView;
}

/// An angle brought into [-pi, pi).
pub fn wrap_angle(a: f32) -> f32 {
    use core::f32::consts::PI;
    (a + PI).rem_euclid(2.0 * PI) - PI
}
