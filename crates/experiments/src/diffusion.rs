//! Training the diffusion copilot (`sa train-diffusion`): demonstrations of the shipped
//! optimal pilot, which sees the goal, flying episodes with random pads; the observations are
//! kept without the goal, so the model learns what an expert does on average over the goals
//! it could have (the 2023 paper's recipe). Only landed episodes are kept: a demonstration of
//! a crash is not what the copilot should pull a pilot toward.
//!
//! Contract: deterministic for its settings (episode seeds from `seed`, the training's draws
//! from `train.seed`); the saved file records the settings, the demonstrations' counts and
//! the command's provenance.

use serde::{Deserialize, Serialize};

use sa_agent::diffusion::{
    Demonstrations, DiffusionConfig, DiffusionPolicy, TrainConfig, TrainReport, encode,
};
use sa_episode::episode::{Episode, episode_seed};
use sa_episode::pilots::{PilotError, PilotKind};
use sa_sim::{EnvConfig, Outcome, Preset, SceneKind};

/// The settings of one diffusion copilot's training, as its file records them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffusionTraining {
    /// Demonstration episodes flown (only the landed ones are kept).
    pub episodes: u32,
    /// Seeds the demonstration episodes.
    pub seed: u64,
    pub model: DiffusionConfig,
    pub train: TrainConfig,
}

impl Default for DiffusionTraining {
    fn default() -> Self {
        DiffusionTraining {
            episodes: 1000,
            seed: 1,
            model: DiffusionConfig::default(),
            train: TrainConfig::default(),
        }
    }
}

/// What the demonstrations were.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DemoSummary {
    pub episodes: u32,
    pub landed: u32,
    pub pairs: usize,
}

/// The optimal pilot's landed episodes as (observation, action point) pairs.
pub fn demonstrations(
    scene: SceneKind,
    preset: Preset,
    episodes: u32,
    seed: u64,
) -> Result<(Demonstrations, DemoSummary), PilotError> {
    let spec = scene.spec();
    let mut env = EnvConfig::new(scene)
        .preset(preset)
        .build()
        .expect("a scene's defaults build");
    let mut pilot = PilotKind::Optimal.make_for(scene, preset)?;
    let mut demos = Demonstrations::new(spec.obs_dim, spec.actions.dims.len());
    let mut landed = 0;
    let (mut obs, mut points) = (Vec::new(), Vec::new());
    for ep in 0..episodes {
        let s = episode_seed(seed, ep);
        let mut e = Episode::begin(env.as_mut(), ep, s);
        pilot.reset(s);
        obs.clear();
        points.clear();
        while e.outcome().is_none() {
            let a = pilot.act(e.obs(), &env.goal(), spec.actions);
            obs.extend_from_slice(e.obs());
            points.extend(encode(spec.actions, a));
            e.step(env.as_mut(), a, None);
        }
        if e.outcome() == Some(Outcome::Success) {
            landed += 1;
            demos.episodes += 1;
            demos.obs.extend_from_slice(&obs);
            demos.points.extend_from_slice(&points);
        }
    }
    let summary = DemoSummary {
        episodes,
        landed,
        pairs: demos.len(),
    };
    Ok((demos, summary))
}

/// Why no model was trained.
#[derive(Debug, thiserror::Error)]
pub enum DiffusionTrainingError {
    #[error(transparent)]
    Pilot(#[from] PilotError),
    #[error("the optimal pilot landed in none of the {0} demonstration episodes")]
    NoLanding(u32),
}

/// Flies the demonstrations and trains on them; `progress` sees each tenth of the training.
/// Returns the model, its training report and the demonstrations' summary.
pub fn train_diffusion(
    scene: SceneKind,
    preset: Preset,
    t: &DiffusionTraining,
    progress: impl FnMut(u64, f32),
) -> Result<(DiffusionPolicy, TrainReport, DemoSummary), DiffusionTrainingError> {
    let (demos, summary) = demonstrations(scene, preset, t.episodes, t.seed)?;
    if demos.is_empty() {
        return Err(DiffusionTrainingError::NoLanding(t.episodes));
    }
    let (policy, report) =
        sa_agent::diffusion::train(scene, t.model.clone(), &demos, &t.train, progress);
    Ok((policy, report, summary))
}
