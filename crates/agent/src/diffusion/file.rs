//! A diffusion copilot's file: safetensors (`eps.{l}.weight` as `[out, in]`, `eps.{l}.bias`,
//! as PyTorch's `nn.Linear` reads them; `obs.mean`, `obs.std`) with a JSON record under
//! `diffusion` in its header, the same record as the `.json` beside a shipped model.
//!
//! Contract: [`load`] checks everything (format version, scene, layer sizes against the
//! scene's observation and action, the schedule's range, every tensor's shape and finiteness,
//! a positive normalisation) before it builds anything, and names what is wrong.

use serde::{Deserialize, Serialize};

use super::{DiffusionConfig, DiffusionPolicy, TrainConfig, TrainReport};
use crate::mlp::Mlp;
use crate::weights::{
    MAX_LAYER_WIDTH, MAX_LAYERS, WeightsError, embedded_record, export_net, import_net,
    serialize_f32, tensor,
};
use sa_sim::SceneKind;

/// Bumped when the layout of diffusion files changes.
pub const FORMAT_VERSION: u32 = 1;

/// The most steps a file may name: far above the 50 of the released code.
pub const MAX_STEPS: usize = 1000;

/// What a diffusion file says it is, and how it was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffusionMeta {
    pub format_version: u32,
    pub scene: String,
    pub model: DiffusionConfig,
    /// Layer sizes of the noise network, input first.
    pub sizes: Vec<usize>,
    pub sample_seed: u64,
    pub train: TrainConfig,
    pub report: TrainReport,
    /// Where the demonstrations came from (the command that made the file fills it).
    pub provenance: serde_json::Value,
    pub crate_version: String,
}

/// The file of a trained model: the safetensors body and its record as JSON.
pub fn save(
    p: &DiffusionPolicy,
    train: &TrainConfig,
    report: &TrainReport,
    provenance: serde_json::Value,
) -> (Vec<u8>, String) {
    let meta = DiffusionMeta {
        format_version: FORMAT_VERSION,
        scene: p.scene.name().into(),
        model: p.cfg.clone(),
        sizes: p.net.sizes().to_vec(),
        sample_seed: p.sample_seed,
        train: train.clone(),
        report: report.clone(),
        provenance,
        crate_version: env!("CARGO_PKG_VERSION").into(),
    };
    let json = serde_json::to_string_pretty(&meta).expect("metadata serialises");
    let mut data = Vec::new();
    export_net("eps", &p.net, &mut data);
    let d = p.obs_mean.len();
    for (name, v) in [("obs.mean", &p.obs_mean), ("obs.std", &p.obs_std)] {
        data.push((
            name.to_string(),
            vec![d],
            v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        ));
    }
    (serialize_f32(&data, "diffusion", json.clone()), json)
}

/// Reads a diffusion copilot for `scene`, refusing (with the reason) any file that is not
/// one; `source` names it in records.
pub fn load(
    body: &[u8],
    scene: SceneKind,
    source: String,
) -> Result<(DiffusionPolicy, DiffusionMeta), WeightsError> {
    let json = embedded_record(body, "diffusion", "diffusion copilot")?;
    let meta: DiffusionMeta =
        serde_json::from_str(&json).map_err(|e| WeightsError::Meta(e.to_string()))?;
    if meta.format_version != FORMAT_VERSION {
        return Err(WeightsError::Meta(format!(
            "diffusion format version {}, this build reads version {FORMAT_VERSION}",
            meta.format_version
        )));
    }
    if meta.scene != scene.name() {
        return Err(WeightsError::Scene {
            expected: scene.name().into(),
            found: meta.scene,
        });
    }
    let m = &meta.model;
    if m.steps == 0
        || m.steps > MAX_STEPS
        || !(m.beta_min > 0.0 && m.beta_min <= m.beta_max && m.beta_max < 1.0)
    {
        return Err(WeightsError::Meta(format!(
            "a schedule of {} steps with betas {} to {} (1 to {MAX_STEPS} steps, 0 < min <= max < 1)",
            m.steps, m.beta_min, m.beta_max
        )));
    }
    let expected = DiffusionPolicy::sizes(scene, m);
    if meta.sizes != expected
        || m.hidden.len() + 2 > MAX_LAYERS
        || m.hidden.iter().any(|&w| w == 0 || w > MAX_LAYER_WIDTH)
    {
        return Err(WeightsError::Architecture {
            expected,
            found: meta.sizes,
        });
    }
    let st = safetensors::SafeTensors::deserialize(body)
        .map_err(|e| WeightsError::Format(e.to_string()))?;
    let params = import_net(&st, "eps", &meta.sizes)?;
    let d = scene.spec().obs_dim;
    let mean = tensor(&st, "obs.mean", &[d])?;
    let std = tensor(&st, "obs.std", &[d])?;
    if let Some(i) = std.iter().position(|s| *s <= 0.0) {
        return Err(WeightsError::Tensor {
            name: "obs.std".into(),
            problem: format!("element {i} is not positive ({})", std[i]),
        });
    }
    let net = Mlp::from_params(&meta.sizes, params)
        .ok_or_else(|| WeightsError::Meta("parameter count".into()))?;
    let p = DiffusionPolicy::from_parts(
        scene,
        meta.model.clone(),
        net,
        mean,
        std,
        meta.sample_seed,
        source,
    );
    Ok((p, meta))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn saved() -> (DiffusionPolicy, Vec<u8>) {
        let d = SceneKind::Lander.spec().obs_dim;
        let p = DiffusionPolicy::new(
            SceneKind::Lander,
            DiffusionConfig {
                hidden: vec![16],
                ..DiffusionConfig::default()
            },
            vec![0.5; d],
            vec![2.0; d],
            9,
        );
        let report = TrainReport {
            updates: 0,
            pairs: 0,
            loss_curve: vec![],
        };
        let (body, _) = save(&p, &TrainConfig::default(), &report, serde_json::json!({}));
        (p, body)
    }

    #[test]
    fn a_saved_model_loads_and_denoises_the_same() {
        let (mut p, body) = saved();
        let (mut q, meta) = load(&body, SceneKind::Lander, "test".into()).unwrap();
        assert_eq!(meta.sizes, vec![18, 16, 2]);
        let obs = [0.3, 1.0, 0.1, -0.4, 0.0, 0.2, 0.0, 0.0];
        assert_eq!(
            p.assist(&obs, &[0.0, 1.0], 0.5),
            q.assist(&obs, &[0.0, 1.0], 0.5)
        );
    }

    #[test]
    fn a_model_of_the_wrong_scene_shape_or_version_is_refused() {
        let (_, body) = saved();
        let e = load(&body, SceneKind::Quadrotor, String::new())
            .err()
            .unwrap();
        assert!(matches!(e, WeightsError::Scene { .. }), "{e}");
        // Another version, and other sizes, in an otherwise intact file.
        let (_, header) = safetensors::SafeTensors::read_metadata(&body).unwrap();
        let json = header.metadata().as_ref().unwrap()["diffusion"].clone();
        let st = safetensors::SafeTensors::deserialize(&body).unwrap();
        let rewrite = |json: String| {
            let tensors: Vec<(String, Vec<usize>, Vec<u8>)> = st
                .tensors()
                .into_iter()
                .map(|(n, t)| (n, t.shape().to_vec(), t.data().to_vec()))
                .collect();
            serialize_f32(&tensors, "diffusion", json)
        };
        let v2 = rewrite(json.replace("\"format_version\": 1", "\"format_version\": 2"));
        let e = load(&v2, SceneKind::Lander, String::new()).err().unwrap();
        assert!(e.to_string().contains("version 2"), "{e}");
        let wide = rewrite(json.replace(
            "\"hidden\": [\n      16\n    ]",
            "\"hidden\": [\n      32\n    ]",
        ));
        let e = load(&wide, SceneKind::Lander, String::new()).err().unwrap();
        assert!(matches!(e, WeightsError::Architecture { .. }), "{e}");
        let e = load(b"not a file", SceneKind::Lander, String::new())
            .err()
            .unwrap();
        assert!(matches!(e, WeightsError::Format(_)), "{e}");
    }
}
