//! Saving and loading a copilot: weights and optimizer state in safetensors (so PyTorch can
//! read them), plus a small JSON metadata record.
//!
//! Contract: a saved copilot is a `.safetensors` body and a `.json` record; the record is also
//! embedded in the body's header, so the body alone is self-describing. Tensors are laid out
//! as PyTorch's `nn.Linear` expects (`q.{l}.weight` is `[out, in]`, `q.{l}.bias` is `[out]`;
//! the same for `target.`; Adam's moments as flat `adam.m` and `adam.v`). Loading checks
//! everything (format, scene, architecture, shapes, finiteness) before touching the copilot:
//! a refused file leaves the current weights exactly as they were.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::copilot::{Copilot, PilotInput};
use super::dqn::DqnConfig;
use super::lstm::{Lstm, tensor_shapes};
use super::mlp::Mlp;
use sa_sim::{ActionSpace, SceneSpec};

/// Bumped when the layout of saved files changes.
pub const FORMAT_VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CopilotMeta {
    pub format_version: u32,
    pub scene: String,
    /// `one_hot`, `none`, `goal` or `decoded` (a goal decoder's estimate; the decoder itself
    /// is the loader's to attach).
    pub input_mode: String,
    /// Layer sizes, input first.
    pub sizes: Vec<usize>,
    /// The alpha the copilot was trained at, for the reader: loading never sets an alpha,
    /// callers pass theirs to `Copilot::act`.
    pub alpha: f32,
    pub env_steps: u64,
    pub updates: u64,
    pub adam_t: u64,
    pub seed: u64,
    pub crate_version: String,
    /// A recurrent copilot's encoder (`DqnConfig::recurrent`): its tensors are
    /// `encoder.online.*` and `encoder.target.*` in `nn.LSTM` layout (the read-out unused),
    /// with its Adam moments `encoder.adam.m` and `encoder.adam.v`. Absent for a
    /// feed-forward copilot, and in files made before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recurrent: Option<RecurrentMeta>,
}

/// What a saved recurrent copilot's encoder is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecurrentMeta {
    pub hidden: usize,
    pub window: usize,
    pub stride: usize,
    pub adam_t: u64,
}

/// The largest recurrent encoder a file may name (the command line's own bounds).
pub const MAX_RECURRENT_HIDDEN: usize = 256;
pub const MAX_RECURRENT_WINDOW: usize = 64;
pub const MAX_RECURRENT_STRIDE: usize = 50;

/// The largest network a file may name: far above any copilot here (14-64-64-6 has 5,574
/// parameters), far below what would exhaust a browser tab.
pub const MAX_LAYERS: usize = 16;
pub const MAX_LAYER_WIDTH: usize = 4096;
pub const MAX_PARAMS: usize = 4_000_000;

#[derive(Debug, Error, PartialEq)]
pub enum WeightsError {
    #[error("not a readable safetensors file: {0}")]
    Format(String),
    #[error("bad metadata record: {0}")]
    Meta(String),
    #[error("saved with format version {found}, this build reads version {FORMAT_VERSION}")]
    Version { found: u32 },
    #[error("these weights are for the {found} scene, not {expected}")]
    Scene { expected: String, found: String },
    #[error("architecture {found:?} does not match this copilot's {expected:?}")]
    Architecture {
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("tensor {name}: {problem}")]
    Tensor { name: String, problem: String },
    #[error("the metadata record and the one inside the weights disagree")]
    Mismatch,
}

/// Weights of one network as PyTorch's `[out, in]` matrices and bias vectors, in bytes.
pub(crate) fn export_net(prefix: &str, net: &Mlp, out: &mut Vec<(String, Vec<usize>, Vec<u8>)>) {
    let sizes = net.sizes();
    for l in 0..sizes.len() - 1 {
        let (n_in, n_out) = (sizes[l], sizes[l + 1]);
        let (w_off, b_off) = net.layer_offsets(l);
        let w = &net.params()[w_off..b_off];
        let mut t = Vec::with_capacity(n_in * n_out * 4);
        for j in 0..n_out {
            for i in 0..n_in {
                t.extend_from_slice(&w[i * n_out + j].to_le_bytes());
            }
        }
        out.push((format!("{prefix}.{l}.weight"), vec![n_out, n_in], t));
        let b: Vec<u8> = net.params()[b_off..b_off + n_out]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        out.push((format!("{prefix}.{l}.bias"), vec![n_out], b));
    }
}

/// A tensor's name under `prefix` (none for a goal decoder's own file).
fn prefixed(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}

/// An LSTM's tensors in `nn.LSTM` + `nn.Linear` layout (see [`super::lstm`]).
fn export_lstm(prefix: &str, net: &Lstm, out: &mut Vec<(String, Vec<usize>, Vec<u8>)>) {
    let (i, h, o) = net.sizes();
    let mut at = 0;
    for (name, shape) in tensor_shapes(i, h, o) {
        let n: usize = shape.iter().product();
        let bytes: Vec<u8> = net.params()[at..at + n]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        at += n;
        out.push((prefixed(prefix, name), shape, bytes));
    }
}

/// An LSTM's parameters read back from [`export_lstm`]'s tensors, every shape checked.
fn import_lstm(
    st: &safetensors::SafeTensors<'_>,
    prefix: &str,
    (i, h, o): (usize, usize, usize),
) -> Result<Vec<f32>, WeightsError> {
    let mut params = Vec::new();
    for (name, shape) in tensor_shapes(i, h, o) {
        params.extend(tensor(st, &prefixed(prefix, name), &shape)?);
    }
    Ok(params)
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Serialises the copilot: the safetensors body and the JSON record (`alpha`: the one it was
/// trained at, recorded for the reader).
pub fn save(copilot: &Copilot, scene: &str, seed: u64, alpha: f32) -> (Vec<u8>, String) {
    let meta = CopilotMeta {
        format_version: FORMAT_VERSION,
        scene: scene.to_string(),
        input_mode: copilot.input_mode.name().into(),
        sizes: copilot.dqn.q.sizes().to_vec(),
        alpha,
        env_steps: copilot.dqn.env_steps,
        updates: copilot.dqn.updates,
        adam_t: copilot.dqn.adam.t,
        seed,
        crate_version: env!("CARGO_PKG_VERSION").into(),
        recurrent: match (copilot.dqn.cfg.recurrent, copilot.dqn.encoder()) {
            (Some(r), Some(e)) => Some(RecurrentMeta {
                hidden: r.hidden,
                window: r.window,
                stride: r.stride,
                adam_t: e.adam.t,
            }),
            _ => None,
        },
    };
    let json = serde_json::to_string_pretty(&meta).expect("metadata serialises");
    let mut tensors = Vec::new();
    export_net("q", &copilot.dqn.q, &mut tensors);
    export_net("target", &copilot.dqn.target, &mut tensors);
    let flat = |name: &str, v: &[f32], out: &mut Vec<(String, Vec<usize>, Vec<u8>)>| {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        out.push((name.to_string(), vec![v.len()], bytes));
    };
    flat("adam.m", &copilot.dqn.adam.m, &mut tensors);
    flat("adam.v", &copilot.dqn.adam.v, &mut tensors);
    if let Some(e) = copilot.dqn.encoder() {
        export_lstm("encoder.online", &e.online, &mut tensors);
        export_lstm("encoder.target", &e.target, &mut tensors);
        flat("encoder.adam.m", &e.adam.m, &mut tensors);
        flat("encoder.adam.v", &e.adam.v, &mut tensors);
    }
    let body = serialize_f32(&tensors, "copilot", json.clone());
    (body, json)
}

/// The record of a saved goal decoder (an LSTM, `sa train-goal-decoder`), embedded in its
/// safetensors body under `goal_decoder`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalDecoderMeta {
    pub format_version: u32,
    pub scene: String,
    pub preset: String,
    /// The pilot whose rollouts it learned from.
    pub pilot: String,
    pub input: usize,
    pub hidden: usize,
    pub output: usize,
    pub episodes: u32,
    pub epochs: u32,
    pub seed: u64,
    /// Mean squared error of the goal estimate over every step of the held-out episodes.
    pub validation_mse: f32,
    /// Share of held-out steps whose estimate is nearest the true goal among the candidates.
    pub validation_nearest: Option<f32>,
    pub crate_version: String,
}

/// Serialises a goal decoder: tensors in `nn.LSTM` + `nn.Linear` layout (see
/// [`super::lstm`]), the record embedded.
pub fn save_goal_decoder(net: &Lstm, meta: &GoalDecoderMeta) -> Vec<u8> {
    let json = serde_json::to_string_pretty(meta).expect("metadata serialises");
    let mut data = Vec::new();
    export_lstm("", net, &mut data);
    serialize_f32(&data, "goal_decoder", json)
}

/// The checks every saved network's record passes first, copilot or goal decoder: the
/// format this build reads, and the scene it was trained on.
fn check_record(version: u32, found: &str, scene: &str) -> Result<(), WeightsError> {
    if version != FORMAT_VERSION {
        return Err(WeightsError::Version { found: version });
    }
    if found != scene {
        return Err(WeightsError::Scene {
            expected: scene.into(),
            found: found.into(),
        });
    }
    Ok(())
}

/// Reads a goal decoder for `scene` whose input is `input` wide and whose output is the
/// scene's goal (`output` values); everything is checked before the network is built.
pub fn load_goal_decoder(
    body: &[u8],
    scene: &str,
    input: usize,
    output: usize,
) -> Result<(Lstm, GoalDecoderMeta), WeightsError> {
    let json = embedded_record(body, "goal_decoder", "goal decoder")?;
    let meta: GoalDecoderMeta =
        serde_json::from_str(&json).map_err(|e| WeightsError::Meta(e.to_string()))?;
    check_record(meta.format_version, &meta.scene, scene)?;
    if meta.input != input
        || meta.output != output
        || meta.hidden == 0
        || meta.hidden > MAX_LAYER_WIDTH
    {
        return Err(WeightsError::Architecture {
            expected: vec![input, 0, output],
            found: vec![meta.input, meta.hidden, meta.output],
        });
    }
    let st = safetensors::SafeTensors::deserialize(body)
        .map_err(|e| WeightsError::Format(e.to_string()))?;
    let params = import_lstm(&st, "", (input, meta.hidden, output))?;
    let net = Lstm::from_params(input, meta.hidden, output, params)
        .ok_or_else(|| WeightsError::Meta("parameter count".into()))?;
    Ok((net, meta))
}

/// A safetensors body of f32 tensors (name, shape, little-endian bytes) with one JSON record
/// embedded in its header under `key`.
pub(crate) fn serialize_f32(
    tensors: &[(String, Vec<usize>, Vec<u8>)],
    key: &str,
    json: String,
) -> Vec<u8> {
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = tensors
        .iter()
        .map(|(n, shape, data)| {
            (
                n.clone(),
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), data)
                    .expect("shape matches data"),
            )
        })
        .collect();
    let mut info = hashbrown::HashMap::new();
    info.insert(key.to_string(), json);
    safetensors::serialize(views, Some(info)).expect("tensors serialise")
}

/// Reads one network back from PyTorch's layout into ours, checking shapes and values.
pub(crate) fn import_net(
    st: &safetensors::SafeTensors<'_>,
    prefix: &str,
    sizes: &[usize],
) -> Result<Vec<f32>, WeightsError> {
    let mut params = Vec::new();
    for l in 0..sizes.len() - 1 {
        let (n_in, n_out) = (sizes[l], sizes[l + 1]);
        let w = tensor(st, &format!("{prefix}.{l}.weight"), &[n_out, n_in])?;
        let b = tensor(st, &format!("{prefix}.{l}.bias"), &[n_out])?;
        let start = params.len();
        params.resize(start + n_in * n_out, 0.0);
        for j in 0..n_out {
            for i in 0..n_in {
                params[start + i * n_out + j] = w[j * n_in + i];
            }
        }
        params.extend_from_slice(&b);
    }
    Ok(params)
}

pub(crate) fn tensor(
    st: &safetensors::SafeTensors<'_>,
    name: &str,
    shape: &[usize],
) -> Result<Vec<f32>, WeightsError> {
    let problem = |p: String| WeightsError::Tensor {
        name: name.to_string(),
        problem: p,
    };
    let t = st.tensor(name).map_err(|e| problem(format!("{e}")))?;
    if t.dtype() != safetensors::Dtype::F32 {
        return Err(problem(format!("dtype {:?}, expected F32", t.dtype())));
    }
    if t.shape() != shape {
        return Err(problem(format!(
            "shape {:?}, expected {shape:?}",
            t.shape()
        )));
    }
    let v = f32s(t.data());
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(problem(format!("element {i} is not finite ({})", v[i])));
    }
    Ok(v)
}

/// Adam's moments `{prefix}.m` and `{prefix}.v` for `n` parameters. A second moment is a
/// running mean of squares: a negative one would turn the first update's step into NaN.
fn adam_moments(
    st: &safetensors::SafeTensors<'_>,
    prefix: &str,
    n: usize,
) -> Result<(Vec<f32>, Vec<f32>), WeightsError> {
    let m = tensor(st, &format!("{prefix}.m"), &[n])?;
    let name = format!("{prefix}.v");
    let v = tensor(st, &name, &[n])?;
    if let Some(i) = v.iter().position(|x| *x < 0.0) {
        return Err(WeightsError::Tensor {
            name,
            problem: format!("element {i} is negative ({})", v[i]),
        });
    }
    Ok((m, v))
}

/// Checks a saved copilot against `copilot` (scene, architecture, shapes, values) and, only
/// if everything is right, replaces its weights, target, optimizer state and counters.
pub fn load_into(
    copilot: &mut Copilot,
    scene: &str,
    body: &[u8],
    json: &str,
) -> Result<CopilotMeta, WeightsError> {
    let meta: CopilotMeta =
        serde_json::from_str(json).map_err(|e| WeightsError::Meta(e.to_string()))?;
    let st = safetensors::SafeTensors::deserialize(body)
        .map_err(|e| WeightsError::Format(e.to_string()))?;
    let (_, header) = safetensors::SafeTensors::read_metadata(body)
        .map_err(|e| WeightsError::Format(e.to_string()))?;
    if let Some(embedded) = header.metadata().as_ref().and_then(|m| m.get("copilot")) {
        let embedded: CopilotMeta =
            serde_json::from_str(embedded).map_err(|e| WeightsError::Meta(e.to_string()))?;
        if embedded != meta {
            return Err(WeightsError::Mismatch);
        }
    }
    check_record(meta.format_version, &meta.scene, scene)?;
    let expected = copilot.dqn.q.sizes().to_vec();
    if meta.sizes != expected || meta.input_mode != copilot.input_mode.name() {
        return Err(WeightsError::Architecture {
            expected,
            found: meta.sizes,
        });
    }
    let ours = copilot
        .dqn
        .cfg
        .recurrent
        .map(|r| (r.hidden, r.window, r.stride));
    let theirs = meta.recurrent.map(|r| (r.hidden, r.window, r.stride));
    if ours != theirs {
        let say = |r: Option<(usize, usize, usize)>| match r {
            Some((h, w, s)) => {
                format!("a recurrent encoder of {h} units over {w} inputs {s} ticks apart")
            }
            None => "no recurrent encoder".into(),
        };
        return Err(WeightsError::Meta(format!(
            "the file holds {}, this copilot has {}",
            say(theirs),
            say(ours)
        )));
    }
    let encoder = match copilot.dqn.encoder() {
        Some(e) => {
            let sizes = e.online.sizes();
            let online = import_lstm(&st, "encoder.online", sizes)?;
            let target = import_lstm(&st, "encoder.target", sizes)?;
            let (m, v) = adam_moments(&st, "encoder.adam", online.len())?;
            Some((online, target, m, v))
        }
        None => None,
    };
    let q = import_net(&st, "q", &expected)?;
    let target = import_net(&st, "target", &expected)?;
    let (m, v) = adam_moments(&st, "adam", q.len())?;
    // Everything checked: commit.
    let dqn = &mut copilot.dqn;
    dqn.q.params_mut().copy_from_slice(&q);
    dqn.target.params_mut().copy_from_slice(&target);
    dqn.adam.m = m;
    dqn.adam.v = v;
    dqn.adam.t = meta.adam_t;
    dqn.env_steps = meta.env_steps;
    dqn.updates = meta.updates;
    if let (Some(e), Some((online, target, m, v)), Some(r)) =
        (dqn.encoder_mut(), encoder, meta.recurrent)
    {
        e.online.params_mut().copy_from_slice(&online);
        e.target.params_mut().copy_from_slice(&target);
        e.adam.m = m;
        e.adam.v = v;
        e.adam.t = r.adam_t;
    }
    Ok(meta)
}

/// The record embedded in a safetensors body, for when only the body is at hand (the
/// shipped assets, a file picked in the browser).
pub fn embedded_meta(body: &[u8]) -> Result<String, WeightsError> {
    embedded_record(body, "copilot", "copilot")
}

/// The JSON record a safetensors body holds under `key` in its header, or why not (`what`
/// names the record in the message): the first read of every saved network.
pub(crate) fn embedded_record(body: &[u8], key: &str, what: &str) -> Result<String, WeightsError> {
    let (_, header) = safetensors::SafeTensors::read_metadata(body)
        .map_err(|e| WeightsError::Format(e.to_string()))?;
    header
        .metadata()
        .as_ref()
        .and_then(|m| m.get(key))
        .cloned()
        .ok_or_else(|| WeightsError::Meta(format!("the file holds no {what} record")))
}

/// A copilot for a scene from a saved body and, optionally, its JSON record (else the one
/// embedded in the body): the one loader the CLI, the pilots and the page use.
pub fn load_for(
    spec: &'static SceneSpec,
    body: &[u8],
    json: Option<&str>,
) -> Result<Copilot, WeightsError> {
    let json = match json {
        Some(j) => j.to_string(),
        None => embedded_meta(body)?,
    };
    load_new(spec.kind.name(), spec.obs_dim, spec.actions, body, &json)
}

/// Builds a copilot of the saved architecture and input mode for a scene with this
/// observation size and action space, then loads the file into it (same checks as
/// [`load_into`]).
pub fn load_new(
    scene: &str,
    obs_dim: usize,
    space: &'static ActionSpace,
    body: &[u8],
    json: &str,
) -> Result<Copilot, WeightsError> {
    let meta: CopilotMeta =
        serde_json::from_str(json).map_err(|e| WeightsError::Meta(e.to_string()))?;
    let bad = |why: &str| WeightsError::Meta(format!("sizes {:?}: {why}", meta.sizes));
    if meta.sizes.len() < 2 || meta.sizes.contains(&0) {
        return Err(bad("need an input and an output layer"));
    }
    // Checked before anything is allocated: the record comes from a file anyone can edit,
    // and the network it names is built before its tensors are read.
    if meta.sizes.len() > MAX_LAYERS + 1 || meta.sizes.iter().any(|&n| n > MAX_LAYER_WIDTH) {
        return Err(bad(&format!(
            "at most {MAX_LAYERS} layers of at most {MAX_LAYER_WIDTH} units"
        )));
    }
    let params = meta.sizes.windows(2).try_fold(0usize, |acc, w| {
        w[0].checked_mul(w[1])
            .and_then(|m| m.checked_add(w[1]))
            .and_then(|n| acc.checked_add(n))
    });
    if params.is_none_or(|n| n > MAX_PARAMS) {
        return Err(bad(&format!("more than {MAX_PARAMS} parameters")));
    }
    if *meta.sizes.last().unwrap() != space.len() {
        return Err(bad("the output does not match the scene's actions"));
    }
    let recurrent = match meta.recurrent {
        Some(r) => {
            if !(1..=MAX_RECURRENT_HIDDEN).contains(&r.hidden)
                || !(1..=MAX_RECURRENT_WINDOW).contains(&r.window)
                || !(1..=MAX_RECURRENT_STRIDE).contains(&r.stride)
                || r.hidden >= meta.sizes[0]
            {
                return Err(WeightsError::Meta(format!(
                    "recurrent encoder {} units, window {}, stride {}: at most {MAX_RECURRENT_HIDDEN} units (fewer than the head's input), a window of 1..={MAX_RECURRENT_WINDOW}, a stride of 1..={MAX_RECURRENT_STRIDE}",
                    r.hidden, r.window, r.stride
                )));
            }
            Some(crate::encoder::Recurrence {
                hidden: r.hidden,
                window: r.window,
                stride: r.stride,
            })
        }
        None => None,
    };
    // A recurrent head reads the encoder's hidden state beside the current input.
    let base = meta.sizes[0] - recurrent.map_or(0, |r| r.hidden);
    let input_mode = match meta.input_mode.as_str() {
        "one_hot" => PilotInput::OneHot,
        "none" => PilotInput::None,
        "goal" if base > obs_dim => PilotInput::Goal {
            dim: base - obs_dim,
        },
        "decoded" if base > obs_dim => PilotInput::Decoded {
            dim: base - obs_dim,
        },
        "goal" | "decoded" => {
            return Err(bad("a goal input needs more values than the observation"));
        }
        other => return Err(WeightsError::Meta(format!("unknown input mode '{other}'"))),
    };
    let cfg = DqnConfig {
        hidden: meta.sizes[1..meta.sizes.len() - 1].to_vec(),
        recurrent,
        ..DqnConfig::default()
    };
    let mut copilot = Copilot::new(obs_dim, space, input_mode, cfg, meta.seed);
    load_into(&mut copilot, scene, body, json)?;
    Ok(copilot)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dqn::DqnConfig;
    use sa_sim::lander::PAPER_ACTIONS;

    fn copilot(seed: u64) -> Copilot {
        Copilot::new(
            8,
            &PAPER_ACTIONS,
            PilotInput::OneHot,
            DqnConfig::default(),
            seed,
        )
    }

    #[test]
    fn round_trip_restores_the_same_q_values() {
        let mut a = copilot(1);
        a.dqn.adam.m[3] = 0.25;
        let (body, json) = save(&a, "lander", 1, 0.6);
        let mut b = copilot(2);
        let meta = load_into(&mut b, "lander", &body, &json).unwrap();
        assert_eq!(meta.sizes, vec![14, 64, 64, 6]);
        assert_eq!(a.dqn.q.params(), b.dqn.q.params());
        assert_eq!(a.dqn.target.params(), b.dqn.target.params());
        assert_eq!(b.dqn.adam.m[3], 0.25);
        let x = vec![0.1; 14];
        assert_eq!(a.dqn.q_values(&x), b.dqn.q_values(&x));
    }

    fn recurrent(seed: u64, hidden: usize) -> Copilot {
        Copilot::new(
            8,
            &PAPER_ACTIONS,
            PilotInput::OneHot,
            DqnConfig {
                hidden: vec![16, 8],
                recurrent: Some(crate::encoder::Recurrence {
                    hidden,
                    window: 4,
                    stride: 2,
                }),
                ..DqnConfig::default()
            },
            seed,
        )
    }

    /// `--save` once refused a recurrent copilot: the format had no place for its encoder.
    #[test]
    fn a_recurrent_copilot_round_trips_with_its_encoder() {
        let mut a = recurrent(1, 6);
        let (body, json) = save(&a, "lander", 1, 0.5);
        assert!(json.contains("\"recurrent\""));
        let mut b = load_new("lander", 8, &PAPER_ACTIONS, &body, &json).unwrap();
        assert!(b.dqn.is_recurrent());
        assert_eq!(a.dqn.encoder_params(), b.dqn.encoder_params());
        // The learner's input is the current 14 values and 4 past ones.
        let x: Vec<f32> = (0..14 * 5).map(|i| (i as f32 * 0.37).sin()).collect();
        assert_eq!(a.dqn.q_values(&x), b.dqn.q_values(&x));
        // A feed-forward file does not load into a recurrent copilot, nor the reverse.
        let (ff, ff_json) = save(&copilot(3), "lander", 3, 0.5);
        assert!(load_into(&mut recurrent(2, 6), "lander", &ff, &ff_json).is_err());
        assert!(load_into(&mut copilot(2), "lander", &body, &json).is_err());
    }

    #[test]
    fn a_recurrent_file_with_a_wrong_encoder_shape_is_refused_and_changes_nothing() {
        let a = recurrent(1, 6);
        let (body, json) = save(&a, "lander", 1, 0.5);
        // A copilot of another encoder width refuses the file by name.
        let mut other = recurrent(5, 7);
        let before = other.dqn.encoder_params().unwrap().to_vec();
        let e = load_into(&mut other, "lander", &body, &json).unwrap_err();
        assert!(matches!(e, WeightsError::Architecture { .. }), "{e}");
        assert_eq!(other.dqn.encoder_params().unwrap(), &before[..]);
        // The same head with another memory: refused by name.
        let mut longer = Copilot::new(
            8,
            &PAPER_ACTIONS,
            PilotInput::OneHot,
            DqnConfig {
                hidden: vec![16, 8],
                recurrent: Some(crate::encoder::Recurrence {
                    hidden: 6,
                    window: 5,
                    stride: 2,
                }),
                ..DqnConfig::default()
            },
            1,
        );
        let e = load_into(&mut longer, "lander", &body, &json).unwrap_err();
        assert!(
            e.to_string()
                .contains("recurrent encoder of 6 units over 4 inputs"),
            "{e}"
        );
        // A record claiming another width than its tensors have: the shapes are checked.
        let forged = json.replace("\"hidden\": 6", "\"hidden\": 7");
        let Err(e) = load_new("lander", 8, &PAPER_ACTIONS, &body, &forged) else {
            panic!("a forged encoder width loaded")
        };
        assert!(
            matches!(
                e,
                WeightsError::Mismatch
                    | WeightsError::Architecture { .. }
                    | WeightsError::Tensor { .. }
            ),
            "{e}"
        );
        // An absurd encoder is refused before anything is built.
        let huge = json.replace("\"hidden\": 6", "\"hidden\": 100000");
        let Err(e) = load_new("lander", 8, &PAPER_ACTIONS, &body, &huge) else {
            panic!("a huge encoder loaded")
        };
        assert!(matches!(e, WeightsError::Meta(_)), "{e}");
    }

    #[test]
    fn load_new_rebuilds_a_goal_input_network_from_the_body_alone() {
        let mut a = Copilot::new(
            8,
            &PAPER_ACTIONS,
            PilotInput::Goal { dim: 1 },
            DqnConfig {
                hidden: vec![16, 8],
                ..DqnConfig::default()
            },
            4,
        );
        let (body, _) = save(&a, "lander", 4, 0.6);
        let json = embedded_meta(&body).unwrap();
        let mut b = load_new("lander", 8, &PAPER_ACTIONS, &body, &json).unwrap();
        assert_eq!(b.input_mode, PilotInput::Goal { dim: 1 });
        let x = vec![0.3; 9];
        assert_eq!(a.dqn.q_values(&x), b.dqn.q_values(&x));
        assert!(matches!(
            load_new("lander", 9, &PAPER_ACTIONS, &body, &json),
            Err(WeightsError::Meta(_))
        ));
        assert!(matches!(
            embedded_meta(b"junk"),
            Err(WeightsError::Format(_))
        ));
    }

    #[test]
    fn a_decoded_copilot_comes_back_decoded_without_its_decoder() {
        let mut a = Copilot::new(
            8,
            &PAPER_ACTIONS,
            PilotInput::Decoded { dim: 1 },
            DqnConfig::default(),
            3,
        );
        let (body, json) = save(&a, "lander", 3, 0.3);
        let mut b = load_new("lander", 8, &PAPER_ACTIONS, &body, &json).unwrap();
        assert_eq!(b.input_mode, PilotInput::Decoded { dim: 1 });
        assert!(b.decoder.is_none(), "the decoder is the loader's to attach");
        let x = vec![0.2; 9];
        assert_eq!(a.dqn.q_values(&x), b.dqn.q_values(&x));
        // A decoded record cannot be loaded into a one-hot copilot.
        let mut one_hot = copilot(1);
        assert!(load_into(&mut one_hot, "lander", &body, &json).is_err());
    }

    #[test]
    fn a_goal_decoder_round_trips_and_a_wrong_one_is_refused() {
        let mut rng = sa_sim::rng::SimRng::new(4);
        let net = Lstm::new(14, 8, 1, || rng.unit());
        let meta = GoalDecoderMeta {
            format_version: FORMAT_VERSION,
            scene: "lander".into(),
            preset: "paper".into(),
            pilot: "laggy".into(),
            input: 14,
            hidden: 8,
            output: 1,
            episodes: 3,
            epochs: 1,
            seed: 4,
            validation_mse: 0.5,
            validation_nearest: Some(0.2),
            crate_version: "test".into(),
        };
        let body = save_goal_decoder(&net, &meta);
        let (back, m) = load_goal_decoder(&body, "lander", 14, 1).unwrap();
        assert_eq!(back, net);
        assert_eq!(m, meta);
        assert!(matches!(
            load_goal_decoder(&body, "quadrotor", 14, 1),
            Err(WeightsError::Scene { .. })
        ));
        assert!(matches!(
            load_goal_decoder(&body, "lander", 14, 2),
            Err(WeightsError::Architecture { .. })
        ));
        assert!(load_goal_decoder(b"junk", "lander", 14, 1).is_err());
        // A copilot file is not a goal decoder.
        let (copilot_body, _) = save(&copilot(1), "lander", 1, 0.5);
        assert!(matches!(
            load_goal_decoder(&copilot_body, "lander", 14, 1),
            Err(WeightsError::Meta(_))
        ));
    }

    #[test]
    fn refused_files_leave_the_copilot_untouched() {
        let good = copilot(1);
        let (body, json) = save(&good, "lander", 1, 0.6);
        let mut target = copilot(2);
        let before = target.dqn.q.params().to_vec();
        let check = |target: &mut Copilot, body: &[u8], json: &str, scene: &str| {
            let e = load_into(target, scene, body, json).unwrap_err();
            assert_eq!(
                target.dqn.q.params(),
                &before[..],
                "changed by a refused load: {e}"
            );
            e
        };
        // Truncated body.
        assert!(matches!(
            check(&mut target, &body[..body.len() / 2], &json, "lander"),
            WeightsError::Format(_)
        ));
        // Not JSON.
        assert!(matches!(
            check(&mut target, &body, "{", "lander"),
            WeightsError::Meta(_)
        ));
        // Another scene.
        assert!(matches!(
            check(&mut target, &body, &json, "quadrotor"),
            WeightsError::Scene { .. }
        ));
        // A different architecture.
        let mut small = Copilot::new(
            8,
            &PAPER_ACTIONS,
            PilotInput::OneHot,
            DqnConfig {
                hidden: vec![32],
                ..DqnConfig::default()
            },
            3,
        );
        let before_small = small.dqn.q.params().to_vec();
        assert!(matches!(
            load_into(&mut small, "lander", &body, &json),
            Err(WeightsError::Architecture { .. })
        ));
        assert_eq!(small.dqn.q.params(), &before_small[..]);
        // A NaN weight.
        let mut nan = copilot(1);
        nan.dqn.q.params_mut()[10] = f32::NAN;
        let (nan_body, nan_json) = save(&nan, "lander", 1, 0.6);
        assert!(matches!(
            check(&mut target, &nan_body, &nan_json, "lander"),
            WeightsError::Tensor { .. }
        ));
        // Metadata that does not belong to the body.
        let other_json = json.replace("\"alpha\": 0.6", "\"alpha\": 0.9");
        assert_ne!(other_json, json);
        assert_eq!(
            check(&mut target, &body, &other_json, "lander"),
            WeightsError::Mismatch
        );
    }

    /// A record naming a huge network used to allocate it (3.6 GB for 30,000-unit layers,
    /// a capacity-overflow panic for 2^31) before any tensor was checked.
    #[test]
    fn a_record_naming_a_huge_network_is_refused_before_allocating() {
        let a = copilot(1);
        let (body, json) = save(&a, "lander", 1, 0.6);
        for sizes in ["[14, 30000, 30000, 6]", "[14, 2147483648, 2147483648, 6]"] {
            let huge = json.replace(
                "\"sizes\": [\n    14,\n    64,\n    64,\n    6\n  ]",
                &format!("\"sizes\": {sizes}"),
            );
            assert_ne!(huge, json, "the sizes were replaced");
            let Err(e) = load_new("lander", 8, &PAPER_ACTIONS, &body, &huge) else {
                panic!("{sizes} was loaded");
            };
            assert!(
                matches!(e, WeightsError::Meta(ref m) if m.contains("at most")),
                "{e}"
            );
        }
    }

    #[test]
    fn a_negative_adam_second_moment_is_refused() {
        let mut a = copilot(1);
        a.dqn.adam.v[5] = -1.0;
        let (body, json) = save(&a, "lander", 1, 0.6);
        let mut b = copilot(2);
        let before = b.dqn.q.params().to_vec();
        let e = load_into(&mut b, "lander", &body, &json).unwrap_err();
        assert!(
            matches!(e, WeightsError::Tensor { ref name, .. } if name == "adam.v"),
            "{e}"
        );
        assert_eq!(b.dqn.q.params(), &before[..]);
    }
}
