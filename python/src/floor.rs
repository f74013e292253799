//! `_core._Floor` and `_core._native_speed`: the speed benchmark's floor and the
//! simulation's own speed (see below), apart from the environments.

use numpy::PyArray1;
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::{InfoCache, Reset, Stepped, index_action};

/// The benchmark's floor (`python/bench/speed.py`): a step that does no simulation but
/// returns what `Env.step` returns (a fresh float32 observation of the lander's size and an
/// info with the same keys, what repeats cached as ours caches it), so it measures what any
/// environment bound like ours costs at the Python boundary.
#[pyclass(module = "shared_autonomy._core")]
pub(crate) struct _Floor {
    obs_dim: usize,
    steps: u32,
    cache: InfoCache,
}

#[pymethods]
impl _Floor {
    #[new]
    fn new(obs_dim: usize) -> Self {
        _Floor {
            obs_dim,
            steps: 0,
            cache: InfoCache::default(),
        }
    }

    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Reset<'py>> {
        self.steps = 0;
        let d = PyDict::new(py);
        d.set_item(intern!(py, "seed"), seed.unwrap_or(0))?;
        Ok((PyArray1::from_vec(py, vec![0.0; self.obs_dim]), d))
    }

    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<Stepped<'py>> {
        let action = index_action(action)?;
        self.steps += 1;
        let d = PyDict::new(py);
        d.set_item(intern!(py, "outcome"), py.None())?;
        d.set_item(intern!(py, "reward_general"), 0.0f32)?;
        d.set_item(intern!(py, "reward_feedback"), 0.0f32)?;
        d.set_item(intern!(py, "reward_goal_shaping"), 0.0f32)?;
        d.set_item(intern!(py, "steps"), self.steps)?;
        d.set_item(intern!(py, "goal"), self.cache.goal(py, vec![0.0])?)?;
        d.set_item(intern!(py, "seed"), self.cache.seed(py, 0)?)?;
        let obs = vec![action as f32; self.obs_dim];
        Ok((
            PyArray1::from_vec(py, obs),
            0.0,
            false,
            self.steps >= 1000,
            d,
        ))
    }
}

/// The benchmark's other bound: steps per second of the environment the Python class wraps
/// (`Recorded<Bare>`, the goal read as `info` reads it), stepped from Rust with `actions`
/// (unseeded resets at each end after `seed`). No environment bound for Python steps faster
/// than its floor and this together allow.
#[pyfunction]
pub(crate) fn _native_speed(scene: &str, actions: Vec<i64>, seed: u64) -> PyResult<f64> {
    use sa_gym::recorded::Recorded;
    use sa_gym::{Bare, GymEnv, SceneId, SceneOptions};
    let id: SceneId = scene.parse().map_err(super::gym_err)?;
    let mut env = Recorded::new(Bare::new(id, &SceneOptions::default()).map_err(super::gym_err)?);
    env.reset(Some(seed)).map_err(super::gym_err)?;
    let start = std::time::Instant::now();
    for &a in &actions {
        let s = env.step(a).map_err(super::gym_err)?;
        std::hint::black_box(env.goal());
        if s.terminated || s.truncated {
            env.reset(None).map_err(super::gym_err)?;
        }
    }
    Ok(actions.len() as f64 / start.elapsed().as_secs_f64())
}
