//! `_core.VectorEnv`: the library's vector environment (`shared_autonomy::gym::vector`) bound
//! for Python, with Gymnasium's info masks, both autoreset modes and pickling.

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use std::sync::Mutex;

use shared_autonomy::gym::vector::{Autoreset, VectorEnv as RustVector, VectorSnapshot};

use super::{Args, ArgsTuple, bad_state, bounds, gym_err, lock, value_err};

/// What `VectorEnv.__reduce__` hands `_restore_vector`: the count, the threads asked for,
/// the autoreset mode, the arguments and the state.
type VectorReduced = (usize, usize, String, ArgsTuple, String);

/// Gymnasium's autoreset mode by its value (`AutoresetMode.NEXT_STEP.value`).
fn autoreset(mode: &str) -> PyResult<Autoreset> {
    match mode {
        "NextStep" => Ok(Autoreset::NextStep),
        "SameStep" => Ok(Autoreset::SameStep),
        other => Err(value_err(format!(
            "autoreset mode '{other}': the vector environment offers NextStep and SameStep"
        ))),
    }
}

/// Many environments stepped in one call from Rust, with the GIL released.
#[pyclass(module = "shared_autonomy._core")]
pub(crate) struct VectorEnv {
    inner: Mutex<RustVector>,
    args: Args,
    asked_threads: usize,
    mode: String,
}

/// Sets `info[key]` and Gymnasium's mask `info["_" + key]` (which environments have it).
fn masked<'py>(
    d: &Bound<'py, PyDict>,
    key: &str,
    value: impl IntoPyObject<'py>,
    mask: Vec<bool>,
) -> PyResult<()> {
    d.set_item(key, value)?;
    d.set_item(format!("_{key}"), PyArray1::from_vec(d.py(), mask))
}

/// A step's infos in Gymnasium's vector layout: one array per key, with its `_key` mask
/// (`outcome` an object array, `None` where the episode goes on; `pilot_action` -1 where
/// there is none).
fn batch_info<'py>(
    py: Python<'py>,
    b: &shared_autonomy::gym::vector::Batch,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = b.reward.len();
    let outcome: Vec<Py<PyAny>> = b
        .outcome
        .iter()
        .map(|o| match o {
            Some(o) => PyString::new(py, o.name()).into_any().unbind(),
            None => py.None(),
        })
        .collect();
    let ended = b.outcome.iter().map(Option::is_some).collect();
    masked(&d, "outcome", PyArray1::from_vec(py, outcome), ended)?;
    for (i, name) in ["reward_general", "reward_feedback", "reward_goal_shaping"]
        .iter()
        .enumerate()
    {
        let col: Vec<f32> = b.parts.iter().map(|p| p[i]).collect();
        masked(&d, name, PyArray1::from_vec(py, col), vec![true; n])?;
    }
    let asked = b.pilot_action.iter().map(|&a| a >= 0).collect();
    masked(
        &d,
        "pilot_action",
        PyArray1::from_slice(py, &b.pilot_action),
        asked,
    )?;
    masked(
        &d,
        "reset",
        PyArray1::from_slice(py, &b.reset),
        vec![true; n],
    )?;
    if !b.final_obs.is_empty() {
        // Same-step autoreset: the ended episodes' last observations, rows of the batch.
        let ended = b
            .terminated
            .iter()
            .zip(&b.truncated)
            .map(|(t, u)| *t || *u)
            .collect();
        let rows = PyArray1::from_slice(py, &b.final_obs).reshape([n, b.final_obs.len() / n])?;
        masked(&d, "final_obs", rows, ended)?;
    }
    Ok(d)
}

#[pymethods]
impl VectorEnv {
    #[new]
    #[pyo3(signature = (num_envs, threads, scene, pilot=None, decoder="raw", beta=3.0, options="{}", autoreset_mode="NextStep"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: usize,
        threads: usize,
        scene: &str,
        pilot: Option<&str>,
        decoder: &str,
        beta: f32,
        options: &str,
        autoreset_mode: &str,
    ) -> PyResult<Self> {
        let mode = autoreset(autoreset_mode)?;
        if !(1..=65_536).contains(&num_envs) {
            return Err(value_err("num_envs must be in 1..=65536"));
        }
        let args = Args::new(scene, pilot, decoder, beta, options);
        let envs = (0..num_envs)
            .map(|_| args.build())
            .collect::<PyResult<Vec<_>>>()?;
        Ok(VectorEnv {
            inner: Mutex::new(RustVector::with_autoreset(envs, threads, mode).map_err(gym_err)?),
            args,
            asked_threads: threads,
            mode: autoreset_mode.to_string(),
        })
    }

    /// Pickling and deep copy, as for `Env`: every environment's running episode and
    /// whether its autoreset is due.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, VectorReduced)> {
        let v = lock(&self.inner);
        let snap = v.snapshot().expect("the package's environments record");
        let state = serde_json::to_string(&snap).map_err(value_err)?;
        let restore = py
            .import("shared_autonomy._core")?
            .getattr("_restore_vector")?;
        Ok((
            restore,
            (
                v.num_envs(),
                self.asked_threads,
                self.mode.clone(),
                self.args.tuple(),
                state,
            ),
        ))
    }

    #[getter]
    fn num_envs(&self) -> usize {
        lock(&self.inner).num_envs()
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        lock(&self.inner).obs_dim()
    }
    #[getter]
    fn n_actions(&self) -> usize {
        lock(&self.inner).n_actions()
    }
    #[getter]
    fn threads(&self) -> usize {
        lock(&self.inner).threads()
    }
    #[getter]
    fn continuous(&self) -> bool {
        lock(&self.inner).continuous()
    }

    fn obs_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let mut out = None;
        lock(&self.inner).for_each(|i, e| {
            if i == 0 {
                out = Some(e.obs_bounds());
            }
        });
        bounds(py, &out.expect("at least one environment"))
    }

    /// One seed (environment `i` gets `seed + i`), or one per environment (`None`: the
    /// next of that environment's stream); `pilot` and `decoder` switch every assisted
    /// environment's, as `Env.reset` does. A refused reset changes nothing.
    #[pyo3(signature = (seed=None, each=None, pilot=None, decoder=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        each: Option<Vec<Option<u64>>>,
        pilot: Option<&str>,
        decoder: Option<&str>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyDict>)> {
        let mut inner = lock(&self.inner);
        let mut switched = if pilot.is_some() || decoder.is_some() {
            let args = self.args.switched(pilot, decoder)?;
            let mut envs = Vec::with_capacity(inner.num_envs());
            let mut failed = None;
            inner.for_each(|_, e| match args.build_after(e) {
                Ok(env) => envs.push(env),
                Err(err) => failed = failed.take().or(Some(err)),
            });
            if let Some(err) = failed {
                return Err(err);
            }
            let mode = autoreset(&self.mode)?;
            let v = RustVector::with_autoreset(envs, self.asked_threads, mode).map_err(gym_err)?;
            Some((args, v))
        } else {
            None
        };
        let v = match &mut switched {
            Some((_, v)) => v,
            None => &mut *inner,
        };
        let (n, d) = (v.num_envs(), v.obs_dim());
        let (obs, pilot) = py
            .detach(|| match &each {
                Some(seeds) => v.reset_each(seeds),
                None => v.reset(seed),
            })
            .map_err(gym_err)?;
        if let Some((args, v)) = switched {
            *inner = v;
            self.args = args;
        }
        let obs = PyArray1::from_vec(py, obs).reshape([n, d])?;
        let info = PyDict::new(py);
        let asked = pilot.iter().map(|&a| a >= 0).collect();
        masked(&info, "pilot_action", PyArray1::from_vec(py, pilot), asked)?;
        Ok((obs, info))
    }

    /// `(obs, rewards, terminations, truncations, infos)` for int64 actions.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<BatchOut<'py>> {
        let mut inner = lock(&self.inner);
        let n = inner.num_envs();
        if actions.len() != n {
            return Err(value_err(format!(
                "{} actions for {n} environments",
                actions.len()
            )));
        }
        let actions = actions.as_slice()?.to_vec();
        let v = &mut *inner;
        let b = py.detach(|| v.step(&actions)).map_err(gym_err)?;
        batch_out(py, b, v.obs_dim())
    }

    /// `step` of continuous landers: an `(n, 2)` float32 array of `[main, lateral]`.
    fn step_throttles<'py>(
        &mut self,
        py: Python<'py>,
        throttles: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<BatchOut<'py>> {
        let mut inner = lock(&self.inner);
        let n = inner.num_envs();
        if throttles.shape() != [n, 2] {
            return Err(value_err(format!(
                "throttles of shape {:?} for {n} environments: expected ({n}, 2)",
                throttles.shape()
            )));
        }
        let flat = throttles.as_array();
        let throttles: Vec<[f32; 2]> = flat.rows().into_iter().map(|r| [r[0], r[1]]).collect();
        let v = &mut *inner;
        let b = py.detach(|| v.step_throttles(&throttles)).map_err(gym_err)?;
        batch_out(py, b, v.obs_dim())
    }
}

/// Gymnasium's `(obs, rewards, terminations, truncations, infos)` of a vector step.
type BatchOut<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyDict>,
);

fn batch_out(
    py: Python<'_>,
    b: shared_autonomy::gym::vector::Batch,
    obs_dim: usize,
) -> PyResult<BatchOut<'_>> {
    let info = batch_info(py, &b)?;
    let n = b.reward.len();
    Ok((
        PyArray1::from_vec(py, b.obs).reshape([n, obs_dim])?,
        PyArray1::from_vec(py, b.reward),
        PyArray1::from_vec(py, b.terminated),
        PyArray1::from_vec(py, b.truncated),
        info,
    ))
}

/// `pickle`'s way back to a `VectorEnv`.
#[pyfunction]
pub(crate) fn _restore_vector(
    num_envs: usize,
    threads: usize,
    mode: &str,
    args: ArgsTuple,
    state: &str,
) -> PyResult<VectorEnv> {
    let (scene, pilot, decoder, beta, options) = args;
    let v = VectorEnv::new(
        num_envs,
        threads,
        &scene,
        pilot.as_deref(),
        &decoder,
        beta,
        &options,
        mode,
    )?;
    let snap: VectorSnapshot = serde_json::from_str(state).map_err(bad_state)?;
    lock(&v.inner).restore(&snap).map_err(gym_err)?;
    Ok(v)
}
