//! The two readings of the paper a run can follow, chosen per run and carried as a value by
//! the scene's configuration, the pilots and the learner (nothing reads a global).
//!
//! - [`Preset::Paper`]: what the paper's text says (the default, and what the page and the
//!   study use): full-power engines, the general reward with the leg-contact term, "landed"
//!   as asleep or both legs down for 50 ticks, height divided by H/2, the laggy pilot
//!   repeating with probability 0.85 and the noisy one replacing its action with probability
//!   0.3, each asked once per step, equation 3 for control sharing, runs of 500 episodes.
//! - [`Preset::Authors`]: what the authors' released notebooks ran (reference sections 2-4
//!   and 7): engines at throttle 0.75 (main 0.875, side 0.75, fuel scaled the same), no
//!   leg-contact term in the general reward (it joins the pad's distance in the shaping only
//!   the optimal pilot trains on), an episode that ends asleep or at the time limit and
//!   succeeds with the hull between the flags (hovering there until the limit counts), height
//!   divided by W/2; the laggy pilot repeating with probability 0.8 and the noisy one
//!   flipping each action dimension with probability 0.15, both asked **twice** per assisted
//!   step (once for the copilot's one-hot, once for the action handed to control sharing)
//!   and once per solo step; the authors' cascade for control sharing; the target network's
//!   period counted in environment steps; runs of 500,000 environment steps.
//!
//! The quadrotor's scene is the same under both (its constants are already the authors'
//! simulator's); its pilots and learner follow the preset.

use core::fmt;
use core::str::FromStr;

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    #[default]
    Paper,
    Authors,
}

impl Preset {
    pub const ALL: [Preset; 2] = [Preset::Paper, Preset::Authors];

    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Authors => "authors",
        }
    }

    /// Main and side engine power when fired (Gymnasium's continuous lander at throttle
    /// 0.75 gives main (0.75 + 1) / 2 and side 0.75).
    pub fn engine_powers(self) -> (f32, f32) {
        match self {
            Preset::Paper => (1.0, 1.0),
            Preset::Authors => (0.875, 0.75),
        }
    }

    /// Environment steps per run, when runs are counted in steps rather than episodes.
    pub fn run_steps(self) -> Option<u64> {
        match self {
            Preset::Paper => None,
            Preset::Authors => Some(500_000),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown preset '{0}' (paper or authors)")]
pub struct UnknownPreset(pub String);

impl FromStr for Preset {
    type Err = UnknownPreset;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownPreset(s.to_string()))
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
