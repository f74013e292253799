//! One participant's rates in one condition: what the analysis, the design's tests and the
//! power all read (its own file, so that neither the analysis nor the design imports the
//! other for it).
//!
//! Contract: counts over replayed, checked test episodes; a rate over no episodes is 0.

use serde::Serialize;

use super::definition::Condition;

#[derive(Clone, Debug, Serialize)]
pub struct ParticipantRates {
    pub participant: String,
    pub condition: Condition,
    pub episodes: u32,
    pub successes: u32,
    pub crashes: u32,
    /// Executed-action changes per step.
    pub action_change_rate: f64,
    /// The share of steps where the copilot's action replaced the participant's (IDA's
    /// autonomy measure; under equation 3, the share it overrode): `None` in a block
    /// without a copilot.
    pub intervention_rate: Option<f64>,
}

impl ParticipantRates {
    pub fn success(&self) -> f64 {
        f64::from(self.successes) / f64::from(self.episodes.max(1))
    }
    pub fn crash(&self) -> f64 {
        f64::from(self.crashes) / f64::from(self.episodes.max(1))
    }
}
