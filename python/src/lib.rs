//! `shared_autonomy._core`: the library's Gymnasium layer (`shared_autonomy::gym`) and a few of
//! its functions, bound for Python. Nothing is computed here that the library does not
//! compute; this file converts arguments and results and maps errors onto Gymnasium's.

use numpy::{
    PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};
use std::sync::{Mutex, MutexGuard, PoisonError};

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

use shared_autonomy::agent::sharing::{
    SharingRule, authors_cascade as cascade, shared_action as eq3,
};
use shared_autonomy::agent::weights;
use shared_autonomy::experiments::{CopilotSpec, Rates, RunSpec, run_with};
use shared_autonomy::golden;
use shared_autonomy::gym::assisted::Assisted;
use shared_autonomy::gym::recorded::{Recorded, Snapshot};
use shared_autonomy::gym::vector::{Autoreset, VectorEnv as RustVector, VectorSnapshot};
use shared_autonomy::gym::{Bare, GymEnv, GymError, GymStep, SceneId, SceneOptions};
use shared_autonomy::pilots::PilotKind;
use shared_autonomy::pilots::decoding::DecoderKind;
use shared_autonomy::render::draw::draw;
use shared_autonomy::render::offscreen::Offscreen;
use shared_autonomy::sim::rng::SimRng;
use shared_autonomy::sim::{ActionSpace, SceneKind};

pyo3::import_exception!(gymnasium.error, InvalidAction);
pyo3::import_exception!(gymnasium.error, ResetNeeded);

fn gym_err(e: GymError) -> PyErr {
    match e {
        GymError::InvalidAction { .. } => InvalidAction::new_err(e.to_string()),
        GymError::ResetNeeded => ResetNeeded::new_err(e.to_string()),
        GymError::Unseeded | GymError::Config(_) => PyValueError::new_err(e.to_string()),
    }
}

fn value_err(e: impl ToString) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The package's arguments for one environment, kept so that a pickled environment is
/// rebuilt from them before its state is put back (`__reduce__`).
#[derive(Clone)]
struct Args {
    scene: String,
    pilot: Option<String>,
    decoder: String,
    beta: f32,
    options: String,
}

type ArgsTuple = (String, Option<String>, String, f32, String);
/// Gymnasium's `(obs, info)`.
type Reset<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>);
/// Gymnasium's `(obs, reward, terminated, truncated, info)`.
type Stepped<'py> = (
    Bound<'py, PyArray1<f32>>,
    f32,
    bool,
    bool,
    Bound<'py, PyDict>,
);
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

impl Args {
    fn new(scene: &str, pilot: Option<&str>, decoder: &str, beta: f32, options: &str) -> Args {
        Args {
            scene: scene.into(),
            pilot: pilot.map(Into::into),
            decoder: decoder.into(),
            beta,
            options: options.into(),
        }
    }

    fn tuple(&self) -> ArgsTuple {
        (
            self.scene.clone(),
            self.pilot.clone(),
            self.decoder.clone(),
            self.beta,
            self.options.clone(),
        )
    }

    /// One environment of either kind, recording its state for copies.
    fn build(&self) -> PyResult<Box<dyn GymEnv>> {
        let id: SceneId = self.scene.parse().map_err(gym_err)?;
        let opts: SceneOptions = serde_json::from_str(&self.options)
            .map_err(|e| value_err(format!("bad environment options: {e}")))?;
        Ok(match self.pilot.as_deref() {
            None if self.decoder != "raw" => {
                return Err(value_err(
                    "decoder is an option of the assisted environments (give a pilot)",
                ));
            }
            None => Box::new(Recorded::new(Bare::new(id, &opts).map_err(gym_err)?)),
            Some(p) => {
                let pilot: PilotKind = p.parse().map_err(value_err)?;
                let decoder: DecoderKind = self.decoder.parse().map_err(value_err)?;
                Box::new(Recorded::new(
                    Assisted::new(id, &opts, pilot, decoder, self.beta).map_err(gym_err)?,
                ))
            }
        })
    }
}

/// A saved state from `__reduce__` that does not read back.
fn bad_state(e: serde_json::Error) -> PyErr {
    value_err(format!("not a saved environment state: {e}"))
}

/// `[low, high]` pairs as Gymnasium's two `Box` arrays.
fn bounds<'py>(
    py: Python<'py>,
    b: &[[f32; 2]],
) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
    let lo: Vec<f32> = b.iter().map(|x| x[0]).collect();
    let hi: Vec<f32> = b.iter().map(|x| x[1]).collect();
    (PyArray1::from_vec(py, lo), PyArray1::from_vec(py, hi))
}

/// A single environment (bare scene or assisted) with Gymnasium's step results.
// The classes hold their state behind a mutex: PyO3 wants them `Sync` (free-threaded
// Python), the scenes are only `Send`. Python calls are serialised per object anyway.
#[pyclass(module = "shared_autonomy._core")]
struct Env(Mutex<EnvState>);

struct EnvState {
    inner: Box<dyn GymEnv>,
    offscreen: Option<Offscreen>,
    args: Args,
}

/// An episode seed as `numpy.uint64`. Unseeded episodes draw full 64-bit seeds, and
/// Gymnasium's vector envs store a Python int's info in a C long array: a seed past 2^63
/// raised OverflowError at the first such autoreset. A uint64 scalar gets a uint64 array, and
/// `reset(seed=info["seed"])` still takes it.
fn seed_scalar(py: Python<'_>, seed: u64) -> PyResult<Bound<'_, PyAny>> {
    static UINT64: pyo3::sync::PyOnceLock<Py<PyAny>> = pyo3::sync::PyOnceLock::new();
    let uint64 = UINT64.get_or_try_init(py, || {
        Ok::<_, PyErr>(py.import("numpy")?.getattr("uint64")?.unbind())
    })?;
    uint64.bind(py).call1((seed,))
}

/// The step's `info`. Built on every step, so its keys are interned and the goal is a tuple
/// of floats (a numpy array per step costs more than the scene's own step).
fn info<'py>(
    py: Python<'py>,
    env: &dyn GymEnv,
    s: Option<&GymStep>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match s {
        Some(s) => {
            d.set_item(intern!(py, "outcome"), s.outcome.map(|o| o.name()))?;
            d.set_item(intern!(py, "reward_general"), s.parts.general)?;
            d.set_item(intern!(py, "reward_feedback"), s.parts.feedback)?;
            d.set_item(intern!(py, "reward_goal_shaping"), s.parts.goal_shaping)?;
            d.set_item(intern!(py, "steps"), s.steps)?;
        }
        None => {
            d.set_item(intern!(py, "outcome"), py.None())?;
            d.set_item(intern!(py, "steps"), 0)?;
        }
    }
    d.set_item(intern!(py, "goal"), PyTuple::new(py, env.goal())?)?;
    d.set_item(intern!(py, "seed"), seed_scalar(py, env.episode_seed())?)?;
    // A step's own (the final state's included), else the state's.
    if let Some(a) = s.and_then(|s| s.pilot_action).or(env.pilot_action()) {
        d.set_item(intern!(py, "pilot_action"), a)?;
    }
    Ok(d)
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (scene, pilot=None, decoder="raw", beta=3.0, options="{}"))]
    fn new(
        scene: &str,
        pilot: Option<&str>,
        decoder: &str,
        beta: f32,
        options: &str,
    ) -> PyResult<Self> {
        let args = Args::new(scene, pilot, decoder, beta, options);
        Ok(Env(Mutex::new(EnvState {
            inner: args.build()?,
            offscreen: None,
            args,
        })))
    }

    /// Pickling and deep copy: rebuilt from the same arguments, then the running episode
    /// replayed (`shared_autonomy::gym::recorded`), so the copy continues bit for bit.
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, (ArgsTuple, String))> {
        let st = lock(&self.0);
        let snap = st
            .inner
            .snapshot()
            .expect("the package's environments record");
        let state = serde_json::to_string(&snap).map_err(value_err)?;
        let restore = py
            .import("shared_autonomy._core")?
            .getattr("_restore_env")?;
        Ok((restore, (st.args.tuple(), state)))
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        lock(&self.0).inner.obs_dim()
    }

    #[getter]
    fn n_actions(&self) -> usize {
        lock(&self.0).inner.n_actions()
    }

    /// `(low, high)` float32 arrays.
    fn obs_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        bounds(py, &lock(&self.0).inner.obs_bounds())
    }

    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Reset<'py>> {
        let mut st = lock(&self.0);
        let obs = st.inner.reset(seed).map_err(gym_err)?;
        Ok((
            PyArray1::from_vec(py, obs),
            info(py, st.inner.as_ref(), None)?,
        ))
    }

    /// `(obs, reward, terminated, truncated, info)`.
    fn step<'py>(&mut self, py: Python<'py>, action: i64) -> PyResult<Stepped<'py>> {
        let mut st = lock(&self.0);
        let s = st.inner.step(action).map_err(gym_err)?;
        let d = info(py, st.inner.as_ref(), Some(&s))?;
        Ok((
            PyArray1::from_vec(py, s.obs),
            s.reward,
            s.terminated,
            s.truncated,
            d,
        ))
    }

    /// The scene drawn by the native offscreen renderer as `[height, width, 3]` uint8.
    fn render_rgb<'py>(
        &mut self,
        py: Python<'py>,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if !(1..=4096).contains(&width) || !(1..=4096).contains(&height) {
            return Err(value_err(
                "the frame must be within 1..=4096 pixels each way",
            ));
        }
        let mut st = lock(&self.0);
        if st
            .offscreen
            .as_ref()
            .is_none_or(|o| o.size() != (width, height))
        {
            st.offscreen = Some(
                Offscreen::new(width, height)
                    .map_err(|e| PyRuntimeError::new_err(e.to_string()))?,
            );
        }
        let frame = draw(&st.inner.view(), None, width, height);
        let gpu = st.offscreen.as_mut().expect("made above");
        let rgba = gpu
            .draw(&frame)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let rgb: Vec<u8> = rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        let flat = PyArray1::from_vec(py, rgb);
        flat.reshape([height as usize, width as usize, 3])
    }
}

/// Many environments stepped in one call from Rust, with the GIL released.
#[pyclass(module = "shared_autonomy._core")]
struct VectorEnv {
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
    /// next of that environment's stream).
    #[pyo3(signature = (seed=None, each=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        each: Option<Vec<Option<u64>>>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyDict>)> {
        let mut inner = lock(&self.inner);
        let (n, d) = (inner.num_envs(), inner.obs_dim());
        let v = &mut *inner;
        let (obs, pilot) = py
            .detach(|| match &each {
                Some(seeds) => v.reset_each(seeds),
                None => v.reset(seed),
            })
            .map_err(gym_err)?;
        let obs = PyArray1::from_vec(py, obs).reshape([n, d])?;
        let info = PyDict::new(py);
        let asked = pilot.iter().map(|&a| a >= 0).collect();
        masked(&info, "pilot_action", PyArray1::from_vec(py, pilot), asked)?;
        Ok((obs, info))
    }

    /// `(obs, rewards, terminations, truncations, infos)` for int64 actions.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let mut inner = lock(&self.inner);
        let (n, d) = (inner.num_envs(), inner.obs_dim());
        if actions.len() != n {
            return Err(value_err(format!(
                "{} actions for {n} environments",
                actions.len()
            )));
        }
        let actions = actions.as_slice()?.to_vec();
        let v = &mut *inner;
        let b = py.detach(|| v.step(&actions)).map_err(gym_err)?;
        let info = batch_info(py, &b)?;
        Ok((
            PyArray1::from_vec(py, b.obs).reshape([n, d])?,
            PyArray1::from_vec(py, b.reward),
            PyArray1::from_vec(py, b.terminated),
            PyArray1::from_vec(py, b.truncated),
            info,
        ))
    }
}

/// The benchmark's floor (`python/bench/speed.py`): a step that does no simulation but
/// returns what `Env.step` returns (a fresh float32 observation of the lander's size and an
/// info with the same keys), so it measures what any environment bound like ours costs at
/// the Python boundary.
#[pyclass(module = "shared_autonomy._core")]
struct _Floor {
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

/// `pickle`'s way back to an `Env` (see `Env.__reduce__`).
#[pyfunction]
fn _restore_env(args: ArgsTuple, state: &str) -> PyResult<Env> {
    let (scene, pilot, decoder, beta, options) = args;
    let env = Env::new(&scene, pilot.as_deref(), &decoder, beta, &options)?;
    let snap: Snapshot = serde_json::from_str(state).map_err(bad_state)?;
    lock(&env.0).inner.restore(&snap).map_err(gym_err)?;
    Ok(env)
}

/// `pickle`'s way back to a `VectorEnv`.
#[pyfunction]
fn _restore_vector(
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

fn space_of(scene: &str) -> PyResult<&'static ActionSpace> {
    let id: SceneId = scene.parse().map_err(gym_err)?;
    Ok(match id {
        SceneId::GymLander => shared_autonomy::sim::lander::GYM_SPEC.actions,
        SceneId::Lander(_) => SceneKind::Lander.spec().actions,
        SceneId::Quadrotor(_) => SceneKind::Quadrotor.spec().actions,
    })
}

fn check_q(q: &[f32], pilot: usize, alpha: f32, space: &ActionSpace) -> PyResult<()> {
    if q.len() != space.len() {
        return Err(value_err(format!(
            "{} Q values for {} actions",
            q.len(),
            space.len()
        )));
    }
    if pilot >= space.len() {
        return Err(InvalidAction::new_err(format!(
            "pilot action {pilot} is not in 0..{}",
            space.len()
        )));
    }
    if !(0.0..=1.0).contains(&alpha) {
        return Err(value_err(format!("alpha must be in [0, 1], got {alpha}")));
    }
    if q.iter().any(|v| !v.is_finite()) {
        return Err(value_err("Q values must be finite"));
    }
    Ok(())
}

/// The paper's control sharing (equation 3): the feasible action most like the pilot's.
#[pyfunction]
#[pyo3(signature = (q_values, pilot_action, alpha, scene="lander-paper"))]
fn shared_action(
    q_values: Vec<f32>,
    pilot_action: usize,
    alpha: f32,
    scene: &str,
) -> PyResult<usize> {
    let space = space_of(scene)?;
    check_q(&q_values, pilot_action, alpha, space)?;
    Ok(eq3(&q_values, pilot_action, alpha, space))
}

/// The authors' cascade (two action dimensions; `first` is the dimension kept first).
#[pyfunction]
#[pyo3(signature = (q_values, pilot_action, alpha, scene="lander-paper", first=1))]
fn authors_cascade(
    q_values: Vec<f32>,
    pilot_action: usize,
    alpha: f32,
    scene: &str,
    first: usize,
) -> PyResult<usize> {
    let space = space_of(scene)?;
    check_q(&q_values, pilot_action, alpha, space)?;
    if space.dims.len() != 2 || first > 1 {
        return Err(value_err(
            "the cascade is defined for two action dimensions, first 0 or 1",
        ));
    }
    Ok(cascade(&q_values, pilot_action, alpha, space, first))
}

/// The golden tests' action stream for a seed: `count` actions below `n_actions`.
#[pyfunction]
fn golden_actions(seed: u64, count: usize, n_actions: i64) -> PyResult<Vec<i64>> {
    if n_actions < 1 || count > 10_000_000 {
        return Err(value_err(
            "n_actions must be positive and count at most 10,000,000",
        ));
    }
    let mut rng = SimRng::new(seed ^ 0xa5a5);
    Ok((0..count)
        .map(|_| rng.int_inclusive(0, n_actions - 1))
        .collect())
}

/// Plays a saved copilot (a `.safetensors` body with its record embedded, as `sa
/// train-copilot --save` writes and the Python example writes from PyTorch) greedily with a
/// simulated pilot: the rates and every episode's outcome.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (path, pilot, alpha, episodes=100, seed=0, preset="paper", scene="lander"))]
fn evaluate_copilot<'py>(
    py: Python<'py>,
    path: &str,
    pilot: &str,
    alpha: f32,
    episodes: u32,
    seed: u64,
    preset: &str,
    scene: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let preset = preset.parse().map_err(value_err)?;
    let scene: SceneKind = scene.parse().map_err(value_err)?;
    let pilot: PilotKind = pilot.parse().map_err(value_err)?;
    if !(0.0..=1.0).contains(&alpha) || episodes == 0 || episodes > 1_000_000 {
        return Err(value_err(
            "alpha must be in [0, 1] and episodes in 1..=1000000",
        ));
    }
    let body = std::fs::read(path).map_err(|e| value_err(format!("reading {path}: {e}")))?;
    let mut copilot = weights::load_for(scene.spec(), &body, None)
        .map_err(|e| value_err(format!("{path}: {e}")))?
        .with_sharing(SharingRule::of(preset));
    let spec = RunSpec {
        scene,
        preset,
        pilot,
        copilot: Some(CopilotSpec {
            learn: false,
            ..CopilotSpec::raw(alpha)
        }),
        episodes,
        steps: None,
        seed,
        solo_asked_twice: false,
        eval: vec![],
        eval_episodes: 0,
    };
    let r = py
        .detach(|| run_with(&spec, Some(&mut copilot), &mut |_, _| {}))
        .map_err(value_err)?;
    let rates = Rates::of(&r.records);
    let d = PyDict::new(py);
    d.set_item("success", rates.success)?;
    d.set_item("crash", rates.crash)?;
    d.set_item("reward", rates.reward)?;
    d.set_item("episodes", rates.episodes)?;
    let outcomes: Vec<&str> = r.records.iter().map(|r| r.outcome.name()).collect();
    d.set_item("outcomes", outcomes)?;
    Ok(d)
}

/// A saved LSTM goal decoder's outputs over one sequence (`[T, inputs]` float32 in,
/// `[T, outputs]` out), computed by the Rust network: what `scripts/check_decoder.py` checks
/// against PyTorch's `nn.LSTM`.
#[pyfunction]
#[pyo3(signature = (path, inputs, scene="lander"))]
fn goal_decoder_outputs<'py>(
    py: Python<'py>,
    path: &str,
    inputs: numpy::PyReadonlyArray2<'py, f32>,
    scene: &str,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let kind: SceneKind = scene.parse().map_err(value_err)?;
    let spec = kind.spec();
    let body = std::fs::read(path).map_err(|e| value_err(format!("reading {path}: {e}")))?;
    let (net, _) = weights::load_goal_decoder(
        &body,
        kind.name(),
        spec.obs_dim + spec.actions.len(),
        spec.goal_dim,
    )
    .map_err(|e| value_err(format!("{path}: {e}")))?;
    let (i, _, o) = net.sizes();
    let shape = inputs.shape();
    if shape[1] != i {
        return Err(value_err(format!(
            "{} inputs per step, the network takes {i}",
            shape[1]
        )));
    }
    let out = net.outputs(inputs.as_slice()?);
    PyArray1::from_vec(py, out).reshape([shape[0], o])
}

/// A scene's frame rate and default time limit, as the core's `SceneSpec` gives them (the
/// package registers its ids and sets `render_fps` from these, never from its own copy).
#[pyfunction]
fn scene_timing(scene: &str) -> PyResult<(u32, u32)> {
    let id: SceneId = scene.parse().map_err(gym_err)?;
    let spec = id.build(&SceneOptions::default()).map_err(gym_err)?.spec();
    Ok((spec.fps, spec.max_steps))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VectorEnv>()?;
    m.add_class::<_Floor>()?;
    m.add_function(wrap_pyfunction!(shared_action, m)?)?;
    m.add_function(wrap_pyfunction!(authors_cascade, m)?)?;
    m.add_function(wrap_pyfunction!(golden_actions, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_copilot, m)?)?;
    m.add_function(wrap_pyfunction!(goal_decoder_outputs, m)?)?;
    m.add_function(wrap_pyfunction!(scene_timing, m)?)?;
    m.add_function(wrap_pyfunction!(_restore_env, m)?)?;
    m.add_function(wrap_pyfunction!(_restore_vector, m)?)?;
    let g = PyDict::new(m.py());
    for (name, committed) in [
        ("PAPER_LANDER", golden::PAPER_LANDER),
        ("GYM_LANDER_WIND", golden::GYM_LANDER_WIND),
        ("QUADROTOR", golden::QUADROTOR),
    ] {
        g.set_item(name, committed)?;
    }
    m.add("GOLDEN", g)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
