//! `_core.VectorEnv`: the library's vector environment (`sa_gym::vector`) bound
//! for Python, with Gymnasium's info masks, both autoreset modes and pickling.

use numpy::{
    PyArray1, PyArray2, PyArray4, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use std::sync::Mutex;

use sa_gym::vector::{Autoreset, VectorEnv as RustVector, VectorSnapshot};

use sa_render::offscreen::Offscreen;

use super::{Args, ArgsTuple, bad_state, bounds, gym_err, lock, rgb_frame, value_err};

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
    /// The renderer, made on the first `render_rgb`.
    offscreen: Mutex<Option<Offscreen>>,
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
/// marking the environments whose single info has that key, and a key only where one has it,
/// as Gymnasium's `SyncVectorEnv` gathers them (`outcome` an object array, `None` where the
/// episode runs on, in every info; the reward's parts in a step's info, not in the reset's
/// that a next-step autoreset gives; `pilot_action` where there is a pilot). Under same-step
/// autoreset an ended environment's infos are its new episode's (its `pilot_action`), and the
/// ended step's are in `final_info`, beside `final_obs`, on a step where an episode ended.
fn batch_info<'py>(
    py: Python<'py>,
    b: &sa_gym::vector::Batch,
    assisted: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = b.reward.len();
    let same_step = !b.final_obs.is_empty();
    let ended: Vec<bool> = (0..n)
        .map(|i| same_step && (b.terminated[i] || b.truncated[i]))
        .collect();
    let stepped: Vec<bool> = ended.iter().map(|e| !e).collect();
    let now = Episodes {
        goal: &b.goal,
        seed: &b.seed,
        steps: &b.steps,
        pilot_action: assisted.then_some(&b.pilot_action[..]),
    };
    // The episode's own keys are every environment's (the new episode's after a same-step
    // autoreset), as each single environment's info has them; the reward's parts are a
    // step's, so not those of a next-step autoreset, whose info is the reset's.
    let stepped: Vec<bool> = stepped
        .iter()
        .zip(&b.reset)
        .map(|(&s, &r)| s && !r)
        .collect();
    step_info(&d, b, &stepped, &vec![true; n], &now)?;
    masked(
        &d,
        "reset",
        PyArray1::from_slice(py, &b.reset),
        vec![true; n],
    )?;
    if ended.contains(&true) {
        let last = PyDict::new(py);
        let then = Episodes {
            goal: &b.final_goal,
            seed: &b.final_seed,
            steps: &b.final_steps,
            pilot_action: assisted.then_some(&b.final_pilot_action[..]),
        };
        step_info(&last, b, &ended, &ended, &then)?;
        masked(&d, "final_info", last, ended.clone())?;
        let rows = PyArray1::from_slice(py, &b.final_obs).reshape([n, b.final_obs.len() / n])?;
        masked(&d, "final_obs", rows, ended)?;
    }
    Ok(d)
}

/// What an info says of each environment's episode: its goal (`num_envs * goal_dim`), seed
/// and ticks, and the assisted pilot's action (`None`: a bare scene, which has no such key,
/// as its single environment has none).
struct Episodes<'a> {
    goal: &'a [f32],
    seed: &'a [u64],
    steps: &'a [u32],
    pilot_action: Option<&'a [i64]>,
}

/// `goal`, `seed` and `steps` for the environments in `rows`, as the single environment's
/// info has them (a `(num_envs, goal_dim)` float32 array, uint64 seeds, int64 ticks).
fn episode_info(d: &Bound<'_, PyDict>, rows: &[bool], e: &Episodes<'_>) -> PyResult<()> {
    let py = d.py();
    let n = rows.len();
    let goal_dim = e.goal.len() / n.max(1);
    let goals = PyArray1::from_slice(py, e.goal).reshape([n, goal_dim])?;
    masked(d, "goal", goals, rows.to_vec())?;
    masked(d, "seed", PyArray1::from_slice(py, e.seed), rows.to_vec())?;
    let steps: Vec<i64> = e.steps.iter().map(|&s| i64::from(s)).collect();
    masked(d, "steps", PyArray1::from_vec(py, steps), rows.to_vec())
}

/// The keys of a step's own infos: `outcome` and the episode's keys for the environments in
/// `episode_rows`, the reward's parts for those in `rows` (left out where none is).
fn step_info(
    d: &Bound<'_, PyDict>,
    b: &sa_gym::vector::Batch,
    rows: &[bool],
    episode_rows: &[bool],
    e: &Episodes<'_>,
) -> PyResult<()> {
    let py = d.py();
    let outcome: Vec<Py<PyAny>> = b
        .outcome
        .iter()
        .zip(rows)
        .map(|(o, &row)| match o {
            Some(o) if row => PyString::new(py, o.name()).into_any().unbind(),
            _ => py.None(),
        })
        .collect();
    masked(
        d,
        "outcome",
        PyArray1::from_vec(py, outcome),
        episode_rows.to_vec(),
    )?;
    // The reward's parts only where some environment stepped (none after a next-step
    // autoreset of them all, as Gymnasium's infos then have no such key).
    let parts = ["reward_general", "reward_feedback", "reward_goal_shaping"];
    for (i, name) in parts.iter().enumerate().filter(|_| rows.contains(&true)) {
        let col: Vec<f32> = b
            .parts
            .iter()
            .zip(rows)
            .map(|(p, &r)| if r { p[i] } else { 0.0 })
            .collect();
        masked(d, name, PyArray1::from_vec(py, col), rows.to_vec())?;
    }
    episode_info(d, episode_rows, e)?;
    if let Some(pilot_action) = e.pilot_action {
        let asked = pilot_action.iter().map(|&a| a >= 0).collect();
        masked(
            d,
            "pilot_action",
            PyArray1::from_slice(py, pilot_action),
            asked,
        )?;
    }
    Ok(())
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
        let args = Args::new(scene, pilot, decoder, beta, options)?;
        let envs = (0..num_envs)
            .map(|_| args.build())
            .collect::<PyResult<Vec<_>>>()?;
        Ok(VectorEnv {
            inner: Mutex::new(RustVector::with_autoreset(envs, threads, mode).map_err(gym_err)?),
            offscreen: Mutex::new(None),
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

    /// Every scene drawn as `single_env.render_rgb` draws it: `[num_envs, height, width, 3]`
    /// uint8, one frame per scene in order.
    fn render_rgb<'py>(
        &self,
        py: Python<'py>,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray4<u8>>> {
        let v = lock(&self.inner);
        let mut offscreen = lock(&self.offscreen);
        let mut rgb = Vec::new();
        let mut first = Ok(());
        v.for_each(|_, e| {
            if first.is_ok() {
                first = rgb_frame(&mut offscreen, &e.view(), width, height, &mut rgb);
            }
        });
        first?;
        let n = v.num_envs();
        PyArray1::from_vec(py, rgb).reshape([n, height as usize, width as usize, 3])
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
        let (goal, seed) = inner.episode_infos();
        let steps = vec![0; n];
        let every = vec![true; n];
        let assisted = self.args.pilot.is_some();
        let e = Episodes {
            goal: &goal,
            seed: &seed,
            steps: &steps,
            pilot_action: assisted.then_some(&pilot[..]),
        };
        episode_info(&info, &every, &e)?;
        // No episode has an outcome yet (the key is there, `None`, as after the single reset).
        let none: Vec<Py<PyAny>> = (0..n).map(|_| py.None()).collect();
        masked(&info, "outcome", PyArray1::from_vec(py, none), every)?;
        if assisted {
            let asked = pilot.iter().map(|&a| a >= 0).collect();
            masked(&info, "pilot_action", PyArray1::from_vec(py, pilot), asked)?;
        }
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
        batch_out(py, b, v.obs_dim(), self.args.pilot.is_some())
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
        let b = py
            .detach(|| v.step_throttles(&throttles))
            .map_err(gym_err)?;
        batch_out(py, b, v.obs_dim(), self.args.pilot.is_some())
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
    b: sa_gym::vector::Batch,
    obs_dim: usize,
    assisted: bool,
) -> PyResult<BatchOut<'_>> {
    let info = batch_info(py, &b, assisted)?;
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
