//! The optimal pilot: a DQN that sees the observation and the private goal, trained with the
//! goal's distance shaping (reference section 4), acting greedily.
//!
//! Contract: wraps a network with a [`PilotInput::Goal`] input; `act` is the argmax of its Q
//! values and draws no randomness, so laggy and noisy pilots built on it stay seeded by their
//! own generators. Trained weights for both scenes ship in `assets/pilots/` ([`Shipped`]), so
//! tests and the browser never retrain; `sa train-pilot` retrains them.

use crate::shipped::Shipped;
use sa_agent::argmax;
use sa_agent::copilot::{Copilot, PilotInput};
use sa_agent::weights::{self, WeightsError};
use sa_sim::{ActionSpace, Preset, SceneKind};

pub struct OptimalPilot {
    net: Copilot,
}

impl OptimalPilot {
    /// Wraps a trained network; refuses one that does not see the goal.
    pub fn new(net: Copilot) -> Result<Self, WeightsError> {
        match net.input_mode {
            PilotInput::Goal { .. } => Ok(OptimalPilot { net }),
            other => Err(WeightsError::Meta(format!(
                "an optimal pilot's network must see the goal, this one's input is '{}'",
                other.name()
            ))),
        }
    }

    /// Loads a saved pilot network (the body alone: the record is embedded in it).
    pub fn from_body(scene: SceneKind, body: &[u8]) -> Result<Self, WeightsError> {
        Self::new(weights::load_for(scene.spec(), body, None)?)
    }

    /// The pilot shipped for this scene (the paper's preset).
    pub fn shipped(scene: SceneKind) -> Self {
        Self::shipped_for(scene, Preset::Paper)
    }

    /// The pilot shipped for this scene under a preset: the authors' lander pilot was
    /// trained under their engines and rules; the quadrotor's scene is the same under both.
    pub fn shipped_for(scene: SceneKind, preset: Preset) -> Self {
        let body = Shipped::optimal_pilot(scene, preset).bytes();
        // The assets are checked by this module's tests; a failure here is a build defect.
        Self::from_body(scene, body).expect("shipped optimal pilot loads")
    }

    pub fn network(&self) -> &Copilot {
        &self.net
    }
}

impl super::Pilot for OptimalPilot {
    fn reset(&mut self, _seed: u64) {}
    fn act(&mut self, obs: &[f32], goal: &[f32], _space: &ActionSpace) -> usize {
        let input = self.net.input(obs, 0, goal);
        argmax(&self.net.q_values(&input))
    }
    fn name(&self) -> String {
        "optimal".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_pilots_load_for_both_scenes() {
        for scene in [SceneKind::Lander, SceneKind::Quadrotor] {
            let p = OptimalPilot::shipped(scene);
            assert!(matches!(p.network().input_mode, PilotInput::Goal { .. }));
        }
    }

    #[test]
    fn a_pilot_network_must_see_the_goal() {
        let spec = SceneKind::Lander.spec();
        let net = Copilot::new(
            spec.obs_dim,
            spec.actions,
            PilotInput::OneHot,
            Default::default(),
            0,
        );
        assert!(OptimalPilot::new(net).is_err());
    }
}
