//! The lander's configuration: which task, wind, dispersion, time limit and solver settings,
//! and the per-reset overrides used to compare with other simulators.

use serde::{Deserialize, Serialize};

/// Which task runs on the shared physics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LanderTask {
    /// The paper's: random pad, six actions, goal-free general reward, +-100 feedback.
    #[default]
    Paper,
    /// Gymnasium LunarLander-v3: centre pad, four actions, Gymnasium's reward.
    Gym,
}

/// Gymnasium's optional wind and turbulence.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wind {
    pub power: f32,
    pub turbulence: f32,
}

impl Default for Wind {
    fn default() -> Self {
        Wind {
            power: 15.0,
            turbulence: 1.5,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LanderConfig {
    pub task: LanderTask,
    /// Human play: a hull touch is forgiven when both legs are already down and the hull is
    /// slower than 1.5 m/s, because the paper made the legs more resistant to crashing for
    /// its participants.
    pub forgiving_legs: bool,
    pub wind: Option<Wind>,
    /// Engine dispersion on (Gymnasium) or off (for trajectory comparisons).
    pub dispersion: bool,
    pub max_steps: u32,
    /// Solver substeps per tick; see the module notes on Box2D's iterations.
    pub solver_iterations: u32,
    /// Gauss-Seidel iterations per substep.
    pub pgs_iterations: u32,
}

impl Default for LanderConfig {
    fn default() -> Self {
        LanderConfig {
            task: LanderTask::Paper,
            forgiving_legs: false,
            wind: None,
            dispersion: true,
            max_steps: 1000,
            solver_iterations: 1,
            pgs_iterations: 20,
        }
    }
}

impl LanderConfig {
    pub fn gym() -> Self {
        LanderConfig {
            task: LanderTask::Gym,
            ..Default::default()
        }
    }
}

/// Options for one reset beyond the seed, for comparisons with other simulators.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ResetOptions {
    /// Replace the random initial push (newtons, applied for one tick).
    pub push: Option<[f32; 2]>,
    /// Replace the random pad chunk (1..=9) in the paper's task.
    pub pad_chunk: Option<u32>,
}
