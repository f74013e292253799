//! `_core._Floor`: the speed benchmark's floor (see below), apart from the environments.

use numpy::PyArray1;
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use super::{Reset, Stepped, seed_scalar};

/// The benchmark's floor (`python/bench/speed.py`): a step that does no simulation but
/// returns what `Env.step` returns (a fresh float32 observation of the lander's size and an
/// info with the same keys), so it measures what any environment bound like ours costs at
/// the Python boundary.
#[pyclass(module = "shared_autonomy._core")]
pub(crate) struct _Floor {
    obs_dim: usize,
    steps: u32,
}

#[pymethods]
impl _Floor {
    #[new]
    fn new(obs_dim: usize) -> Self {
        _Floor { obs_dim, steps: 0 }
    }

    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Reset<'py>> {
        self.steps = 0;
        let d = PyDict::new(py);
        d.set_item(intern!(py, "seed"), seed.unwrap_or(0))?;
        Ok((PyArray1::from_vec(py, vec![0.0; self.obs_dim]), d))
    }

    fn step<'py>(&mut self, py: Python<'py>, action: i64) -> PyResult<Stepped<'py>> {
        self.steps += 1;
        let d = PyDict::new(py);
        d.set_item(intern!(py, "outcome"), py.None())?;
        d.set_item(intern!(py, "reward_general"), 0.0f32)?;
        d.set_item(intern!(py, "reward_feedback"), 0.0f32)?;
        d.set_item(intern!(py, "reward_goal_shaping"), 0.0f32)?;
        d.set_item(intern!(py, "steps"), self.steps)?;
        d.set_item(intern!(py, "goal"), PyTuple::new(py, [0.0f32])?)?;
        d.set_item(intern!(py, "seed"), seed_scalar(py, 0)?)?;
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
