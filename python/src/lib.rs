//! `shared_autonomy._core`: the library's Gymnasium layer (`sa_gym`) and a few of
//! its functions, bound for Python. Nothing is computed here that the library does not
//! compute; this file converts arguments and results and maps errors onto Gymnasium's. The
//! single environment is here; the vector environment is in `vector.rs`, the module's
//! functions in `functions.rs`, the benchmark's floor in `floor.rs`.

mod diffusion;
mod floor;
mod functions;
mod vector;

use numpy::{PyArray1, PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use std::sync::{Mutex, MutexGuard, PoisonError};

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

use sa_episode::golden;
use sa_episode::pilots::PilotKind;
use sa_episode::pilots::decoding::DecoderKind;
use sa_gym::assisted::Assisted;
use sa_gym::recorded::{Recorded, Snapshot};
use sa_gym::{Bare, GymEnv, GymError, GymStep, SceneId, SceneOptions};
use sa_render::draw::draw;
use sa_render::offscreen::Offscreen;

pyo3::import_exception!(gymnasium.error, InvalidAction);
pyo3::import_exception!(gymnasium.error, ResetNeeded);

fn gym_err(e: GymError) -> PyErr {
    match e {
        GymError::InvalidAction { .. }
        | GymError::InvalidThrottle(..)
        | GymError::ContinuousAction
        | GymError::DiscreteAction => InvalidAction::new_err(e.to_string()),
        GymError::ResetNeeded | GymError::NotReset => ResetNeeded::new_err(e.to_string()),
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
    scene: SceneId,
    pilot: Option<PilotKind>,
    decoder: DecoderKind,
    beta: f32,
    options: SceneOptions,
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
impl Args {
    /// The Python arguments, parsed once into the core's types (a bad one is refused here,
    /// naming it, before anything is built).
    fn new(
        scene: &str,
        pilot: Option<&str>,
        decoder: &str,
        beta: f32,
        options: &str,
    ) -> PyResult<Args> {
        let scene: SceneId = scene.parse().map_err(gym_err)?;
        let options: SceneOptions = serde_json::from_str(options)
            .map_err(|e| value_err(format!("bad environment options: {e}")))?;
        let decoder: DecoderKind = decoder.parse().map_err(value_err)?;
        if pilot.is_none() && decoder != DecoderKind::Raw {
            return Err(value_err(
                "decoder is an option of the assisted environments (give a pilot)",
            ));
        }
        let pilot = pilot
            .map(|p| p.parse::<PilotKind>().map_err(value_err))
            .transpose()?;
        Ok(Args {
            scene,
            pilot,
            decoder,
            beta,
            options,
        })
    }

    /// The arguments as Python passes them, for pickling: each reads back as itself.
    fn tuple(&self) -> ArgsTuple {
        (
            self.scene.name().into(),
            self.pilot.map(|p| p.to_string()),
            self.decoder.to_string(),
            self.beta,
            serde_json::to_string(&self.options).expect("options serialise"),
        )
    }

    /// These arguments with another pilot or decoder (Gymnasium's reset options of the
    /// assisted environment); what the agent sees must keep its width (`obs_dim`).
    fn switched(&self, pilot: Option<&str>, decoder: Option<&str>) -> PyResult<Args> {
        if self.pilot.is_none() {
            return Err(value_err(
                "pilot and decoder are reset options of the assisted environments (built \
                 with a pilot); a bare scene takes no reset options",
            ));
        }
        Ok(Args {
            pilot: match pilot {
                Some(p) => Some(p.parse().map_err(value_err)?),
                None => self.pilot,
            },
            decoder: match decoder {
                Some(d) => d.parse().map_err(value_err)?,
                None => self.decoder,
            },
            ..self.clone()
        })
    }

    /// A fresh environment of `self`, carrying on `from`'s stream of unseeded seeds.
    fn build_after(&self, from: &dyn GymEnv) -> PyResult<Box<dyn GymEnv>> {
        let mut env = self.build()?;
        if env.obs_dim() != from.obs_dim() {
            return Err(value_err(format!(
                "decoder '{}' shows the agent {} values where this environment's observation \
                 has {}: the observation space cannot change at reset (make another \
                 environment)",
                self.decoder,
                env.obs_dim(),
                from.obs_dim()
            )));
        }
        let seeds = from
            .snapshot()
            .expect("the package's environments record")
            .seeds;
        env.restore(&Snapshot {
            seeds,
            ..Snapshot::default()
        })
        .map_err(gym_err)?;
        Ok(env)
    }

    /// One environment of either kind, recording its state for copies.
    fn build(&self) -> PyResult<Box<dyn GymEnv>> {
        Ok(match self.pilot {
            None => Box::new(Recorded::new(
                Bare::new(self.scene, &self.options).map_err(gym_err)?,
            )),
            Some(pilot) => Box::new(Recorded::new(
                Assisted::new(self.scene, &self.options, pilot, self.decoder, self.beta)
                    .map_err(gym_err)?,
            )),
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
    cache: InfoCache,
    offscreen: Option<Offscreen>,
    args: Args,
}

/// An episode seed as `shared_autonomy.envs.EpisodeSeed`, an `int` of its own type: JSON
/// takes it (a `numpy.uint64` it did not), and Gymnasium's vector envs keep it in an object
/// array, where a plain int's C long array overflowed past 2^63 (see its docstring).
fn seed_scalar(py: Python<'_>, seed: u64) -> PyResult<Bound<'_, PyAny>> {
    static SEED: pyo3::sync::PyOnceLock<Py<PyAny>> = pyo3::sync::PyOnceLock::new();
    let class = SEED.get_or_try_init(py, || {
        Ok::<_, PyErr>(
            py.import("shared_autonomy.envs")?
                .getattr("EpisodeSeed")?
                .unbind(),
        )
    })?;
    class.bind(py).call1((seed,))
}

/// What an `info` repeats from step to step, built once: the episode's seed as an
/// `EpisodeSeed` (a Python call each step otherwise) and the goal's tuple, built again only
/// when the goal moves (the quadrotor's bearing does, the lander's pad does not). Both are
/// immutable, so every info may hold the same object.
#[derive(Default)]
pub(crate) struct InfoCache {
    seed: Option<(u64, Py<PyAny>)>,
    goal: Option<(Vec<f32>, Py<PyTuple>)>,
}

impl InfoCache {
    pub(crate) fn seed<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyAny>> {
        match &self.seed {
            Some((s, obj)) if *s == seed => Ok(obj.bind(py).clone()),
            _ => {
                let obj = seed_scalar(py, seed)?;
                self.seed = Some((seed, obj.clone().unbind()));
                Ok(obj)
            }
        }
    }

    pub(crate) fn goal<'py>(
        &mut self,
        py: Python<'py>,
        goal: Vec<f32>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        match &self.goal {
            Some((g, obj)) if *g == goal => Ok(obj.bind(py).clone()),
            _ => {
                let obj = PyTuple::new(py, &goal)?;
                self.goal = Some((goal, obj.clone().unbind()));
                Ok(obj)
            }
        }
    }
}

/// The step's `info`. Built on every step, so its keys are interned, the goal is a tuple of
/// floats (a numpy array per step costs more than the scene's own step) and what repeats
/// comes from the [`InfoCache`].
fn info<'py>(
    py: Python<'py>,
    env: &dyn GymEnv,
    cache: &mut InfoCache,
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
    d.set_item(intern!(py, "goal"), cache.goal(py, env.goal())?)?;
    d.set_item(intern!(py, "seed"), cache.seed(py, env.episode_seed())?)?;
    // A step's own (the final state's included), else the state's.
    if let Some(a) = s.and_then(|s| s.pilot_action).or(env.pilot_action()) {
        d.set_item(intern!(py, "pilot_action"), a)?;
    }
    Ok(d)
}

/// An action given to `step`: anything with `__index__`, else Gymnasium's `InvalidAction`.
pub(crate) fn index_action(action: &Bound<'_, PyAny>) -> PyResult<i64> {
    action.extract().map_err(|_| {
        let shown = action
            .repr()
            .map_or_else(|_| "?".into(), |r| r.to_string_lossy().into_owned());
        InvalidAction::new_err(format!(
            "action {} is not an integer action",
            sa_gym::cut(&shown)
        ))
    })
}

fn stepped<'py>(py: Python<'py>, st: &mut EnvState, s: GymStep) -> PyResult<Stepped<'py>> {
    let d = info(py, st.inner.as_ref(), &mut st.cache, Some(&s))?;
    Ok((
        PyArray1::from_vec(py, s.obs),
        s.reward,
        s.terminated,
        s.truncated,
        d,
    ))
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
        let args = Args::new(scene, pilot, decoder, beta, options)?;
        Ok(Env(Mutex::new(EnvState {
            inner: args.build()?,
            cache: InfoCache::default(),
            offscreen: None,
            args,
        })))
    }

    /// Pickling and deep copy: rebuilt from the same arguments, then the running episode
    /// replayed (`sa_gym::recorded`), so the copy continues bit for bit.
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

    /// Gymnasium's `continuous`: the action is the `[main, lateral]` throttle.
    #[getter]
    fn continuous(&self) -> bool {
        lock(&self.0).inner.continuous()
    }

    /// `(low, high)` float32 arrays.
    fn obs_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        bounds(py, &lock(&self.0).inner.obs_bounds())
    }

    /// A new episode; `pilot` or `decoder` switch the assisted environment's pilot or what
    /// the agent is told of it from this episode on (the unseeded seed stream goes on). A
    /// refused reset changes nothing.
    #[pyo3(signature = (seed=None, pilot=None, decoder=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        pilot: Option<&str>,
        decoder: Option<&str>,
    ) -> PyResult<Reset<'py>> {
        let mut guard = lock(&self.0);
        let st = &mut *guard;
        if pilot.is_none() && decoder.is_none() {
            let obs = st.inner.reset(seed).map_err(gym_err)?;
            return Ok((
                PyArray1::from_vec(py, obs),
                info(py, st.inner.as_ref(), &mut st.cache, None)?,
            ));
        }
        let args = st.args.switched(pilot, decoder)?;
        let mut inner = args.build_after(st.inner.as_ref())?;
        let obs = inner.reset(seed).map_err(gym_err)?;
        st.inner = inner;
        st.args = args;
        Ok((
            PyArray1::from_vec(py, obs),
            info(py, st.inner.as_ref(), &mut st.cache, None)?,
        ))
    }

    /// `(obs, reward, terminated, truncated, info)`. `action` is anything with `__index__`
    /// (an int, a numpy integer); anything else is Gymnasium's `InvalidAction`. The Python
    /// class binds this as its `step` itself, so a step makes no Python call of its own.
    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<Stepped<'py>> {
        let action = index_action(action)?;
        let mut st = lock(&self.0);
        let s = st.inner.step(action).map_err(gym_err)?;
        stepped(py, &mut st, s)
    }

    /// `step` of the continuous lander: the main and lateral throttle.
    fn step_throttle<'py>(
        &mut self,
        py: Python<'py>,
        main: f32,
        lateral: f32,
    ) -> PyResult<Stepped<'py>> {
        let mut st = lock(&self.0);
        let s = st.inner.step_throttle([main, lateral]).map_err(gym_err)?;
        stepped(py, &mut st, s)
    }

    /// The scene drawn by the native offscreen renderer as `[height, width, 3]` uint8.
    fn render_rgb<'py>(
        &mut self,
        py: Python<'py>,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let mut st = lock(&self.0);
        let st = &mut *st;
        let mut rgb = Vec::new();
        rgb_frame(&mut st.offscreen, &st.inner.view(), width, height, &mut rgb)?;
        PyArray1::from_vec(py, rgb).reshape([height as usize, width as usize, 3])
    }
}

/// Draws a scene's view with the native offscreen renderer (made, or remade at another
/// size, on first use) and appends its RGB bytes, row by row, to `out`.
fn rgb_frame(
    offscreen: &mut Option<Offscreen>,
    view: &sa_sim::SceneView,
    width: u32,
    height: u32,
    out: &mut Vec<u8>,
) -> PyResult<()> {
    if !(1..=4096).contains(&width) || !(1..=4096).contains(&height) {
        return Err(value_err(
            "the frame must be within 1..=4096 pixels each way",
        ));
    }
    if offscreen
        .as_ref()
        .is_none_or(|o| o.size() != (width, height))
    {
        *offscreen = Some(
            Offscreen::new(width, height).map_err(|e| PyRuntimeError::new_err(e.to_string()))?,
        );
    }
    let frame = draw(view, None, width, height);
    let gpu = offscreen.as_mut().expect("made above");
    let rgba = gpu
        .draw(&frame)
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    out.extend(rgba.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]));
    Ok(())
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

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<vector::VectorEnv>()?;
    m.add_class::<diffusion::DiffusionCopilot>()?;
    m.add_class::<floor::_Floor>()?;
    m.add_function(wrap_pyfunction!(floor::_native_speed, m)?)?;
    m.add_function(wrap_pyfunction!(functions::shared_action, m)?)?;
    m.add_function(wrap_pyfunction!(functions::authors_cascade, m)?)?;
    m.add_function(wrap_pyfunction!(functions::golden_actions, m)?)?;
    m.add_function(wrap_pyfunction!(functions::golden_throttles, m)?)?;
    m.add_function(wrap_pyfunction!(functions::evaluate_copilot, m)?)?;
    m.add_function(wrap_pyfunction!(functions::goal_decoder_outputs, m)?)?;
    m.add_function(wrap_pyfunction!(functions::scene_timing, m)?)?;
    m.add_function(wrap_pyfunction!(_restore_env, m)?)?;
    m.add_function(wrap_pyfunction!(vector::_restore_vector, m)?)?;
    let g = PyDict::new(m.py());
    for (name, committed) in [
        ("PAPER_LANDER", golden::PAPER_LANDER),
        ("GYM_LANDER_WIND", golden::GYM_LANDER_WIND),
        ("CONTINUOUS_LANDERS", golden::CONTINUOUS_LANDERS),
        ("QUADROTOR", golden::QUADROTOR),
    ] {
        g.set_item(name, committed)?;
    }
    m.add("GOLDEN", g)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
