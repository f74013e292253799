//! The package's functions over the library: control sharing as the Rust copilot shares,
//! the golden tests' action stream, a saved copilot flown with a simulated pilot, a saved
//! goal decoder's outputs, and a scene's timing.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use sa_agent::sharing::{authors_cascade as cascade, check_alpha, shared_action as eq3};
use sa_agent::weights;
use sa_episode::golden;
use sa_episode::pilots::PilotKind;
use sa_experiments::{CopilotSpec, Rates, RunSpec, run_with};
use sa_gym::{SceneId, SceneOptions};
use sa_sim::rng::SimRng;
use sa_sim::{ActionSpace, SceneKind};

use super::{InvalidAction, gym_err, value_err};

fn space_of(scene: &str) -> PyResult<&'static ActionSpace> {
    let id: SceneId = scene.parse().map_err(gym_err)?;
    Ok(match id {
        SceneId::GymLander => sa_sim::lander::GYM_SPEC.actions,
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
    check_alpha(alpha).map_err(value_err)?;
    if q.iter().any(|v| !v.is_finite()) {
        return Err(value_err("Q values must be finite"));
    }
    Ok(())
}

/// The paper's control sharing (equation 3): the feasible action most like the pilot's.
#[pyfunction]
#[pyo3(signature = (q_values, pilot_action, alpha, scene="lander-paper"))]
pub(crate) fn shared_action(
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
pub(crate) fn authors_cascade(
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
pub(crate) fn golden_actions(seed: u64, count: usize, n_actions: i64) -> PyResult<Vec<i64>> {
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

/// The continuous golden test's throttle stream (`golden::continuous_landers`): `count`
/// `[main, lateral]` pairs.
#[pyfunction]
pub(crate) fn golden_throttles(count: usize) -> PyResult<Vec<[f32; 2]>> {
    if count > 10_000_000 {
        return Err(value_err("count must be at most 10,000,000"));
    }
    let mut rng = golden::continuous_throttles();
    Ok((0..count).map(|_| rng()).collect())
}

/// Plays a saved copilot (a `.safetensors` body with its record embedded, as `sa
/// train-copilot --save` writes and the Python example writes from PyTorch) greedily with a
/// simulated pilot: the rates and every episode's outcome.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (path, pilot, alpha, episodes=100, seed=0, preset="paper", scene="lander"))]
pub(crate) fn evaluate_copilot<'py>(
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
    check_alpha(alpha).map_err(value_err)?;
    if episodes == 0 || episodes > 1_000_000 {
        return Err(value_err("episodes must be in 1..=1000000"));
    }
    let body = std::fs::read(path).map_err(|e| value_err(format!("reading {path}: {e}")))?;
    let mut copilot = weights::load_for(scene.spec(), &body, None)
        .map_err(|e| value_err(format!("{path}: {e}")))?
        .with_preset_sharing(preset);
    let greedy = CopilotSpec {
        learn: false,
        ..CopilotSpec::raw(alpha)
    };
    let spec = RunSpec::episodes(scene, preset, pilot, Some(greedy), episodes, seed);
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
pub(crate) fn goal_decoder_outputs<'py>(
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
pub(crate) fn scene_timing(scene: &str) -> PyResult<(u32, u32)> {
    let id: SceneId = scene.parse().map_err(gym_err)?;
    let spec = id.build(&SceneOptions::default()).map_err(gym_err)?.spec();
    Ok((spec.fps, spec.max_steps))
}
