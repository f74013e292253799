//! The lander's configuration: which task, wind, dispersion, time limit and solver settings,
//! and the per-reset overrides used to compare with other simulators.

use crate::error::OutOfRange;
use serde::{Deserialize, Serialize};

use crate::Preset;

/// Gymnasium's default gravity, m/s^2.
pub const GRAVITY: f32 = -10.0;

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

/// When a landing on the paper's task counts as a success.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LandingRule {
    /// The preset's rule (the paper's: both legs down for 50 ticks, or the lander asleep;
    /// the authors': see `Preset`). A timeout is a timeout.
    #[default]
    Paper,
    /// The authors' human game (`lunar_lander_for_humans.py`): a success once the lander
    /// has been between the flags at ground level (a leg touching) for the last 50 ticks with
    /// both legs down at least once in them; a timeout is a failure.
    Human,
}

impl LandingRule {
    pub fn name(self) -> &'static str {
        match self {
            LandingRule::Paper => "paper",
            LandingRule::Human => "human",
        }
    }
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
    /// Engine powers and, on the paper's task, the reward, landing rule and observation
    /// scaling (see [`Preset`]).
    pub preset: Preset,
    /// Human play: a hull touch is forgiven when both legs are already down and the hull is
    /// slower than 1.5 m/s, because the paper made the legs more resistant to crashing for
    /// its participants.
    pub forgiving_legs: bool,
    /// The paper's task only: when a landing succeeds.
    pub landing: LandingRule,
    pub wind: Option<Wind>,
    /// Gymnasium's `gravity` (m/s^2), in (-12, 0) as Gymnasium allows.
    pub gravity: f32,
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
            preset: Preset::Paper,
            forgiving_legs: false,
            landing: LandingRule::Paper,
            wind: None,
            gravity: GRAVITY,
            dispersion: true,
            max_steps: super::MAX_STEPS,
            solver_iterations: 1,
            pgs_iterations: 20,
        }
    }
}

impl LanderConfig {
    /// Refuses settings that would hang or break the simulation (solver counts that take
    /// forever, a non-finite or absurd wind), naming the field; the defaults pass.
    pub fn check(&self) -> Result<(), OutOfRange> {
        let within = |name: &str, v: u32, max: u32| {
            if (1..=max).contains(&v) {
                Ok(())
            } else {
                Err(OutOfRange::new(name, format!("in 1..={max}"), v))
            }
        };
        within("solver_iterations", self.solver_iterations, 64)?;
        within("pgs_iterations", self.pgs_iterations, 256)?;
        within("max_steps", self.max_steps, 1_000_000)?;
        // Gymnasium's own range: the lander must fall, and its engines must hold it up.
        if !(self.gravity > -12.0 && self.gravity < 0.0) {
            return Err(OutOfRange::new("gravity", "in (-12, 0)", self.gravity));
        }
        if let Some(w) = self.wind {
            for (name, v) in [("wind.power", w.power), ("wind.turbulence", w.turbulence)] {
                if !v.is_finite() || v.abs() > 1000.0 {
                    return Err(OutOfRange::new(name, "finite and within 1000", v));
                }
            }
        }
        Ok(())
    }

    /// The paper's task under a preset.
    pub fn for_preset(preset: Preset) -> Self {
        LanderConfig {
            preset,
            ..Default::default()
        }
    }

    /// Whether the authors' task rules apply (their preset on the paper's task; Gymnasium's
    /// task keeps Gymnasium's rules).
    pub fn authors_rules(&self) -> bool {
        self.preset == Preset::Authors && self.task == LanderTask::Paper
    }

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
