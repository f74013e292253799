//! The diffusion copilot for Python: the shipped model behind the `diffusion` and `ida`
//! rules, as the Rust copilot shares control with it (the same `share_by`), for an agent
//! of the assisted environment or a loop of one's own; and its continuous throttle for the
//! continuous lander. No logic here: every decision is the library's.

use numpy::{PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;

use sa_agent::copilot::{Copilot, PilotInput};
use sa_agent::dqn::DqnConfig;
use sa_agent::sharing::SharingRule;
use sa_episode::pilots::decoding::share_by;
use sa_sim::{Preset, SceneKind, Throttle};

use super::{InvalidAction, value_err};

/// The shipped diffusion copilot of a scene under a preset, sharing control by ``rule``
/// (``"diffusion"`` or ``"ida"``, optionally with its level in the name, ``"diffusion-0.6"``)
/// at level ``gamma`` (default: the rule's chosen level).
#[pyclass(module = "shared_autonomy._core")]
pub struct DiffusionCopilot {
    /// Behind a lock: the copilot keeps network buffers it writes while acting.
    copilot: std::sync::Mutex<Copilot>,
    scene: SceneKind,
    rule: SharingRule,
}

#[pymethods]
impl DiffusionCopilot {
    #[new]
    #[pyo3(signature = (scene="lander", preset="paper", rule="diffusion", gamma=None))]
    fn new(scene: &str, preset: &str, rule: &str, gamma: Option<f32>) -> PyResult<Self> {
        let scene: SceneKind = scene.parse().map_err(value_err)?;
        let preset: Preset = preset.parse().map_err(value_err)?;
        let mut rule: SharingRule = rule.parse().map_err(value_err)?;
        if !matches!(rule, SharingRule::Diffusion(_)) {
            return Err(value_err(format!(
                "rule '{rule}' is not a diffusion rule (diffusion or ida); shared_action and authors_cascade share by Q values"
            )));
        }
        if let Some(g) = gamma {
            rule = rule.with_gamma(g).map_err(value_err)?;
        }
        let spec = scene.spec();
        // The copilot's own Q network is never read by these rules.
        let base = Copilot::new(
            spec.obs_dim,
            spec.actions,
            PilotInput::OneHot,
            DqnConfig::default(),
            0,
        );
        Ok(DiffusionCopilot {
            copilot: std::sync::Mutex::new(share_by(base, scene, preset, rule)),
            scene,
            rule,
        })
    }

    /// The rule's name, its level included when it is not the chosen one.
    #[getter]
    fn rule(&self) -> String {
        self.rule.name()
    }

    #[getter]
    fn gamma(&self) -> f32 {
        match self.rule {
            SharingRule::Diffusion(d) => d.gamma(),
            _ => unreachable!("built only with a diffusion rule"),
        }
    }

    /// The executed action for the pilot's action on this observation (the scene's own
    /// observation, without the goal).
    fn act(&self, obs: PyReadonlyArray1<'_, f32>, pilot_action: i64) -> PyResult<usize> {
        let spec = self.scene.spec();
        let obs = self.observation(&obs)?;
        if pilot_action < 0 || pilot_action as usize >= spec.actions.len() {
            return Err(InvalidAction::new_err(format!(
                "pilot action {pilot_action} is not in 0..{}",
                spec.actions.len()
            )));
        }
        let pilot = pilot_action as usize;
        let mut c = self
            .copilot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let input = c.input(&obs, pilot, &vec![0.0; spec.goal_dim]);
        Ok(c.act_greedy(&input, pilot, 0.0))
    }

    /// The continuous lander's executed throttle ``[main, lateral]`` for the pilot's throttle:
    /// the denoised point itself (the diffusion rule; IDA judges discrete actions only).
    fn act_throttle(
        &self,
        obs: PyReadonlyArray1<'_, f32>,
        throttle: [f32; 2],
    ) -> PyResult<[f32; 2]> {
        if self.scene != SceneKind::Lander {
            return Err(value_err(
                "a throttle is the lander's: the quadrotor's actions are discrete",
            ));
        }
        if throttle.iter().any(|v| !v.is_finite()) {
            return Err(InvalidAction::new_err("a throttle must be finite"));
        }
        let obs = self.observation(&obs)?;
        let pilot = Throttle {
            main: throttle[0],
            lateral: throttle[1],
        };
        let t = self
            .copilot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .act_throttle(&obs, pilot)
            .ok_or_else(|| {
                value_err(
                    "IDA's judge weighs discrete actions: use rule='diffusion' for a throttle",
                )
            })?;
        Ok([t.main, t.lateral])
    }
}

impl DiffusionCopilot {
    fn observation(&self, obs: &PyReadonlyArray1<'_, f32>) -> PyResult<Vec<f32>> {
        let d = self.scene.spec().obs_dim;
        if obs.len() != d {
            return Err(value_err(format!(
                "an observation of the {} has {d} values, got {}",
                self.scene.name(),
                obs.len()
            )));
        }
        let v = obs.as_slice().map_err(value_err)?.to_vec();
        if v.iter().any(|x| !x.is_finite()) {
            return Err(value_err("the observation must be finite"));
        }
        Ok(v)
    }
}
