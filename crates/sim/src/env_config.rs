//! One way to build a scene: an [`EnvConfig`] names the scene, the preset and whatever
//! differs from the scene's defaults (the episode time limit, the lander's task, wind, gravity
//! and landing rules), and [`EnvConfig::build`] checks it and builds it. The CLI, the
//! experiments, gym, the study, the game and Python build their scenes through it.
//!
//! Contract: `build` either returns a scene every setting of which was applied, or an
//! error naming the setting; a setting the scene does not have (wind on the quadrotor, the
//! Gymnasium task's wind on the paper's task) is refused, never ignored. The defaults
//! (`EnvConfig::new`) always build.

use super::lander::{LanderTask, LandingRule, Wind};
use super::{Env, Lander, LanderConfig, Preset, Quadrotor, QuadrotorConfig, SceneKind};
use crate::error::OutOfRange;

/// How to build a scene; `None` fields keep the scene's defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvConfig {
    pub scene: SceneKind,
    /// The scene's rules (only the lander's differ between presets).
    pub preset: Preset,
    /// The lander's task: the paper's (random pad, six actions) or Gymnasium's
    /// LunarLander-v3 (centre pad, four actions, its reward).
    pub task: LanderTask,
    /// The episode time limit in ticks (a study's, Gymnasium's `max_episode_steps`).
    pub max_steps: Option<u32>,
    /// Gymnasium's wind and turbulence (its task only).
    pub wind: Option<Wind>,
    /// Gymnasium's `gravity`, m/s^2 (the lander only; either task).
    pub gravity: Option<f32>,
    /// The lander's human-play rules (a study's `forgiving_legs` and `landing`).
    pub forgiving_legs: Option<bool>,
    pub landing: Option<LandingRule>,
}

/// A setting the scene cannot take.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvConfigError {
    #[error(transparent)]
    Range(#[from] OutOfRange),
    #[error("{0} is a setting of the lander only")]
    LanderOnly(&'static str),
    #[error("wind is an option of the Gymnasium lander only")]
    WindNeedsGymTask,
}

impl EnvConfig {
    /// The scene with its defaults, under the paper's preset.
    pub fn new(scene: SceneKind) -> Self {
        EnvConfig {
            scene,
            preset: Preset::Paper,
            task: LanderTask::Paper,
            max_steps: None,
            wind: None,
            gravity: None,
            forgiving_legs: None,
            landing: None,
        }
    }

    pub fn preset(self, preset: Preset) -> Self {
        EnvConfig { preset, ..self }
    }

    pub fn max_steps(self, max_steps: Option<u32>) -> Self {
        EnvConfig { max_steps, ..self }
    }

    /// Gymnasium's LunarLander-v3 task on this physics.
    pub fn gym_lander() -> Self {
        EnvConfig {
            task: LanderTask::Gym,
            ..EnvConfig::new(SceneKind::Lander)
        }
    }

    /// Builds the scene, refusing a setting it does not take or a value that would break it.
    pub fn build(&self) -> Result<Box<dyn Env + Send>, EnvConfigError> {
        match self.scene {
            SceneKind::Lander => {
                let mut cfg = LanderConfig {
                    task: self.task,
                    preset: self.preset,
                    ..LanderConfig::default()
                };
                if let Some(w) = self.wind {
                    if self.task != LanderTask::Gym {
                        return Err(EnvConfigError::WindNeedsGymTask);
                    }
                    cfg.wind = Some(w);
                }
                if let Some(m) = self.max_steps {
                    cfg.max_steps = m;
                }
                if let Some(g) = self.gravity {
                    cfg.gravity = g;
                }
                if let Some(f) = self.forgiving_legs {
                    cfg.forgiving_legs = f;
                }
                if let Some(l) = self.landing {
                    cfg.landing = l;
                }
                cfg.check()?;
                Ok(Box::new(Lander::new(cfg)))
            }
            SceneKind::Quadrotor => {
                for (set, name) in [
                    (self.task != LanderTask::Paper, "task"),
                    (self.wind.is_some(), "wind"),
                    (self.gravity.is_some(), "gravity"),
                    (self.forgiving_legs.is_some(), "forgiving_legs"),
                    (self.landing.is_some(), "landing"),
                ] {
                    if set {
                        return Err(if name == "wind" {
                            EnvConfigError::WindNeedsGymTask
                        } else {
                            EnvConfigError::LanderOnly(name)
                        });
                    }
                }
                let mut cfg = QuadrotorConfig::default();
                if let Some(m) = self.max_steps {
                    cfg.max_steps = m;
                }
                cfg.check()?;
                Ok(Box::new(Quadrotor::new(cfg)))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_build_for_every_scene_and_preset() {
        for scene in [SceneKind::Lander, SceneKind::Quadrotor] {
            for preset in [Preset::Paper, Preset::Authors] {
                let env = EnvConfig::new(scene).preset(preset).build().unwrap();
                assert_eq!(env.kind(), scene);
            }
        }
        let gym = EnvConfig::gym_lander().build().unwrap();
        assert_eq!(gym.action_space().len(), 4);
    }

    #[test]
    fn a_time_limit_is_applied_and_settings_a_scene_lacks_are_refused() {
        let mut env = EnvConfig::new(SceneKind::Quadrotor)
            .max_steps(Some(3))
            .build()
            .unwrap();
        env.reset(0);
        let mut steps = 0;
        while env.step(env.noop_action()).outcome.is_none() {
            steps += 1;
        }
        assert_eq!(steps, 2, "the third tick ends it");
        let windy = EnvConfig {
            wind: Some(Wind::default()),
            ..EnvConfig::new(SceneKind::Lander)
        };
        assert_eq!(windy.build().err(), Some(EnvConfigError::WindNeedsGymTask));
        let legs = EnvConfig {
            forgiving_legs: Some(true),
            ..EnvConfig::new(SceneKind::Quadrotor)
        };
        assert_eq!(
            legs.build().err(),
            Some(EnvConfigError::LanderOnly("forgiving_legs"))
        );
        let zero = EnvConfig::new(SceneKind::Lander).max_steps(Some(0)).build();
        assert!(
            zero.err()
                .unwrap()
                .to_string()
                .starts_with("max_steps must be in 1..=")
        );
    }
}
