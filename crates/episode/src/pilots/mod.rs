//! Pilots: whatever chooses the pilot's action each tick, from the full state including the
//! private goal. Simulated pilots stand in for people in experiments and tests.
//!
//! Contract: a pilot sees the observation and the goal and returns an action index of the
//! scene's action space. Any randomness comes from a generator it was given a seed for.

pub mod decoding;
pub mod heuristic;
pub mod keyboard;
pub mod optimal;
pub mod simulated;

use core::fmt;
use core::str::FromStr;

use serde::{Deserialize, Serialize};

pub use heuristic::{GoalSignalQuadrotor, HeuristicLander, HeuristicQuadrotor};
pub use optimal::OptimalPilot;
pub use simulated::{LaggyPilot, Noise, NoisyPilot, NonePilot, SensorPilot};

use sa_sim::{ActionSpace, Preset, SceneKind};

/// Whatever picks the pilot's action each tick: a simulated pilot, in experiments, tests
/// and the page's simulated modes.
pub trait Pilot {
    /// Start of an episode; seeds the pilot's randomness and clears its memory.
    fn reset(&mut self, seed: u64);
    fn act(&mut self, obs: &[f32], goal: &[f32], space: &ActionSpace) -> usize;
    fn name(&self) -> String;
    /// Whether the last action came from a held key: a model of a person holds none while
    /// idle (the page's rules then share control at alpha 0); every other pilot always acts.
    fn holding(&self) -> bool {
        true
    }
}

impl<P: Pilot + ?Sized> Pilot for Box<P> {
    fn reset(&mut self, seed: u64) {
        (**self).reset(seed)
    }
    fn act(&mut self, obs: &[f32], goal: &[f32], space: &ActionSpace) -> usize {
        (**self).act(obs, goal, space)
    }
    fn name(&self) -> String {
        (**self).name()
    }
    fn holding(&self) -> bool {
        (**self).holding()
    }
}

/// The named simulated pilots of the experiments and the page.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PilotKind {
    /// Always the no-op.
    None,
    /// Lander only: steers toward the pad, never fires the main engine.
    Sensor,
    /// Quadrotor only: hovers and yaws toward the target.
    GoalSignal,
    /// The optimal pilot repeating its previous action with probability 0.85 (the authors'
    /// preset: 0.8).
    Laggy,
    /// The optimal pilot replaced by a uniformly random action with probability 0.3 (the
    /// authors' preset: each action dimension changed with probability 0.15).
    Noisy,
    /// The shipped DQN that sees the goal.
    Optimal,
    /// The hand-written goal-aware controller.
    Heuristic,
    /// A model of a person at the page's keys (reaction time, decisions a few times a
    /// second, idle stretches, lapses; `keyboard::Cohort`), the default cohort's middle
    /// participant. A surrogate, not a person.
    Keyboard,
}

/// The probabilities of reference section 4: the paper's text, and the authors' code.
pub const LAG_REPEAT: f32 = 0.85;
pub const NOISE_EPSILON: f32 = 0.3;
pub const AUTHORS_LAG_REPEAT: f32 = 0.8;
pub const AUTHORS_NOISE_PER_DIMENSION: f32 = 0.15;

/// How often an assisted step asks its pilot for an action. The authors' harness asks twice:
/// once inside the wrapped environment's step for the one-hot the copilot sees, once in the
/// learning loop for the action handed to control sharing; a stateful or random pilot can
/// answer differently (the laggy pilot then keeps its action with probability 0.8 x 0.8 per
/// step). A solo step always asks once.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PilotCalls {
    #[default]
    Once,
    TwicePerAssistedStep,
    /// Twice on every step, solo ones too: the solo pilot the assisted runs of the authors'
    /// harness actually flew with (for the laggy pilot, a lag of 0.8 x 0.8).
    TwicePerStep,
}

impl PilotCalls {
    pub fn of(preset: Preset) -> PilotCalls {
        match preset {
            Preset::Paper => PilotCalls::Once,
            Preset::Authors => PilotCalls::TwicePerAssistedStep,
        }
    }
}

impl PilotKind {
    pub const ALL: [PilotKind; 8] = [
        PilotKind::None,
        PilotKind::Sensor,
        PilotKind::GoalSignal,
        PilotKind::Laggy,
        PilotKind::Noisy,
        PilotKind::Optimal,
        PilotKind::Heuristic,
        PilotKind::Keyboard,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PilotKind::None => "none",
            PilotKind::Sensor => "sensor",
            PilotKind::GoalSignal => "goal-signal",
            PilotKind::Laggy => "laggy",
            PilotKind::Noisy => "noisy",
            PilotKind::Optimal => "optimal",
            PilotKind::Heuristic => "heuristic",
            PilotKind::Keyboard => "keyboard",
        }
    }

    /// The paper's pilots of Table 1 for a scene (the quadrotor's goal-signalling pilot
    /// takes the sensor pilot's place).
    pub fn table(scene: SceneKind) -> [PilotKind; 4] {
        match scene {
            SceneKind::Lander => [
                PilotKind::None,
                PilotKind::Sensor,
                PilotKind::Laggy,
                PilotKind::Noisy,
            ],
            SceneKind::Quadrotor => [
                PilotKind::None,
                PilotKind::GoalSignal,
                PilotKind::Laggy,
                PilotKind::Noisy,
            ],
        }
    }

    /// The alpha the paper used with this pilot (Table 1); the quadrotor reuses the
    /// lander's choices, the goal-signalling pilot the sensor pilot's.
    pub fn paper_alpha(self) -> f32 {
        match self {
            PilotKind::None => 0.0,
            PilotKind::Sensor | PilotKind::GoalSignal => 0.2,
            PilotKind::Laggy => 0.8,
            PilotKind::Noisy => 0.5,
            PilotKind::Optimal | PilotKind::Heuristic => 1.0,
            // Not in the paper: the noisy pilot's, a competent pilot with lapses.
            PilotKind::Keyboard => 0.5,
        }
    }

    /// Builds the pilot for a scene under the paper's preset.
    pub fn make(self, scene: SceneKind) -> Result<Box<dyn Pilot + Send>, PilotError> {
        self.make_for(scene, Preset::Paper)
    }

    /// Whether this pilot is built on the shipped optimal pilot (so a page flying it needs
    /// that network; `make_for` asks for it exactly for these).
    pub fn uses_optimal_pilot(self) -> bool {
        matches!(
            self,
            PilotKind::Laggy | PilotKind::Noisy | PilotKind::Optimal | PilotKind::Keyboard
        )
    }

    /// Builds the pilot for a scene under a preset (its lag, its noise and its optimal
    /// pilot); refuses a pilot the scene has no definition for.
    pub fn make_for(
        self,
        scene: SceneKind,
        preset: Preset,
    ) -> Result<Box<dyn Pilot + Send>, PilotError> {
        let noop = scene.spec().noop;
        let (lag, noise) = match preset {
            Preset::Paper => (LAG_REPEAT, Noise::EpsilonGreedy(NOISE_EPSILON)),
            Preset::Authors => (
                AUTHORS_LAG_REPEAT,
                Noise::PerDimension(AUTHORS_NOISE_PER_DIMENSION),
            ),
        };
        let optimal = || OptimalPilot::shipped_for(scene, preset);
        Ok(match (self, scene) {
            (PilotKind::None, _) => Box::new(NonePilot { noop }),
            (PilotKind::Sensor, SceneKind::Lander) => Box::new(SensorPilot),
            (PilotKind::GoalSignal, SceneKind::Quadrotor) => Box::new(GoalSignalQuadrotor),
            (PilotKind::Sensor | PilotKind::GoalSignal, _) => {
                return Err(PilotError::NotForScene {
                    pilot: self.name(),
                    scene: scene.name(),
                });
            }
            (PilotKind::Laggy, _) => Box::new(LaggyPilot::new(optimal(), lag)),
            (PilotKind::Noisy, _) => Box::new(NoisyPilot::new(optimal(), noise)),
            (PilotKind::Optimal, _) => Box::new(optimal()),
            (PilotKind::Heuristic, SceneKind::Lander) => Box::new(HeuristicLander),
            (PilotKind::Heuristic, SceneKind::Quadrotor) => Box::new(HeuristicQuadrotor),
            (PilotKind::Keyboard, _) => Box::new(keyboard::KeyboardPilot::new(
                optimal(),
                keyboard::Cohort::default().typical(scene.spec().fps),
                noop,
            )),
        })
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PilotError {
    #[error(
        "unknown pilot '{0}' (none, sensor, goal-signal, laggy, noisy, optimal, heuristic, keyboard)"
    )]
    Unknown(String),
    #[error("the {pilot} pilot is not defined for the {scene} scene")]
    NotForScene {
        pilot: &'static str,
        scene: &'static str,
    },
}

impl FromStr for PilotKind {
    type Err = PilotError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PilotKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| PilotError::Unknown(s.to_string()))
    }
}

impl fmt::Display for PilotKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
