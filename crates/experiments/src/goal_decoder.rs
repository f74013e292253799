//! Training the supervised goal predictor (the paper's section 4): rollouts of a simulated
//! pilot flying alone, then an LSTM fitted by backpropagation through time to predict the
//! goal at every step from the sequence of (observation, one-hot of the pilot's action).
//!
//! Contract: deterministic for its settings (rollout seeds, initialisation and minibatch
//! order all come from `seed`); validation episodes use seeds no training episode used.

use sa_agent::adam::{Adam, clip_grad_norm};
use sa_agent::decoder::LstmGoalDecoder;
use sa_agent::lstm::Lstm;
use sa_agent::weights::{FORMAT_VERSION, GoalDecoderMeta};
use sa_episode::episode::{Episode, episode_seed};
use sa_episode::pilots::decoding::goal_candidates;
use sa_episode::pilots::{PilotError, PilotKind};
use sa_sim::rng::SimRng;
use sa_sim::{EnvConfig, Preset, SceneKind};

/// How a goal decoder is trained (the authors: 32 units, 1,000 rollouts, Adam at 1e-2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoalDecoderTraining {
    pub episodes: u32,
    pub epochs: u32,
    pub hidden: usize,
    pub lr: f32,
    /// Sequences per Adam step (their gradients summed).
    pub batch: usize,
    pub grad_clip: f32,
    pub validation_episodes: u32,
    pub seed: u64,
}

impl Default for GoalDecoderTraining {
    fn default() -> Self {
        GoalDecoderTraining {
            episodes: 1000,
            epochs: 30,
            hidden: 32,
            lr: 1e-2,
            batch: 16,
            grad_clip: 1.0,
            validation_episodes: 100,
            seed: 1,
        }
    }
}

/// One rollout as the LSTM sees it: inputs `T x (obs + actions)` and the goal at each step.
pub struct Sequence {
    pub inputs: Vec<f32>,
    pub targets: Vec<f32>,
}

/// `episodes` rollouts of `pilot` flying alone, the episode seeds drawn from `seed`.
pub fn rollouts(
    scene: SceneKind,
    preset: Preset,
    pilot: PilotKind,
    episodes: u32,
    seed: u64,
) -> Result<Vec<Sequence>, PilotError> {
    let spec = scene.spec();
    let mut env = EnvConfig::new(scene)
        .preset(preset)
        .build()
        .expect("a scene's defaults build");
    let mut p = pilot.make_for(scene, preset)?;
    let mut x = Vec::new();
    let mut out = Vec::with_capacity(episodes as usize);
    for ep in 0..episodes {
        let s = episode_seed(seed, ep);
        // The pilot alone, through the one episode step.
        let mut e = Episode::begin(env.as_mut(), ep, s);
        p.reset(s);
        let mut seq = Sequence {
            inputs: Vec::new(),
            targets: Vec::new(),
        };
        while e.outcome().is_none() {
            let goal = env.goal();
            let a = p.act(e.obs(), &goal, spec.actions);
            LstmGoalDecoder::features(e.obs(), a, spec.actions.len(), &mut x);
            seq.inputs.extend_from_slice(&x);
            seq.targets.extend_from_slice(&goal);
            e.step(env.as_mut(), a, None);
        }
        out.push(seq);
    }
    Ok(out)
}

/// Mean squared error over every step of `seqs`, and the share of steps whose estimate is
/// nearest the true goal among the scene's candidates (`None` without a candidate set).
pub fn evaluate(
    net: &Lstm,
    seqs: &[Sequence],
    candidates: Option<&[Vec<f32>]>,
) -> (f32, Option<f32>) {
    let (_, _, o) = net.sizes();
    let (mut se, mut n, mut right, mut steps) = (0.0f64, 0usize, 0usize, 0usize);
    for s in seqs {
        let ys = net.outputs(&s.inputs);
        for (y, t) in ys.chunks_exact(o).zip(s.targets.chunks_exact(o)) {
            for (a, b) in y.iter().zip(t) {
                se += f64::from((a - b) * (a - b));
                n += 1;
            }
            if let Some(c) = candidates {
                let dist = |g: &Vec<f32>, v: &[f32]| -> f32 {
                    g.iter().zip(v).map(|(p, q)| (p - q) * (p - q)).sum()
                };
                let nearest = c
                    .iter()
                    .min_by(|p, q| dist(p, y).total_cmp(&dist(q, y)))
                    .expect("candidates");
                right += usize::from(dist(nearest, t) < 1e-9);
                steps += 1;
            }
        }
    }
    let mse = (se / n.max(1) as f64) as f32;
    (mse, candidates.map(|_| right as f32 / steps.max(1) as f32))
}

/// Trains a goal decoder on `pilot`'s rollouts; `tick` is called after every epoch with its
/// number and the validation figures.
pub fn train_goal_decoder(
    scene: SceneKind,
    preset: Preset,
    pilot: PilotKind,
    cfg: GoalDecoderTraining,
    mut tick: impl FnMut(u32, f32, Option<f32>),
) -> Result<(Lstm, GoalDecoderMeta), PilotError> {
    let spec = scene.spec();
    let train = rollouts(scene, preset, pilot, cfg.episodes, cfg.seed)?;
    let held_out = rollouts(
        scene,
        preset,
        pilot,
        cfg.validation_episodes,
        cfg.seed ^ 0x9a1d_0ec0,
    )?;
    let candidates = goal_candidates(scene).ok();
    let mut rng = SimRng::new(cfg.seed);
    let input = spec.obs_dim + spec.actions.len();
    let mut net = Lstm::new(input, cfg.hidden, spec.goal_dim, || rng.unit());
    let mut adam = Adam::new(net.params().len(), cfg.lr);
    let mut grad = vec![0.0f32; net.params().len()];
    let mut order: Vec<usize> = (0..train.len()).collect();
    let mut validation = evaluate(&net, &held_out, candidates.as_deref());
    for epoch in 0..cfg.epochs {
        // A seeded Fisher-Yates shuffle.
        for i in (1..order.len()).rev() {
            let j = rng.int_inclusive(0, i as i64) as usize;
            order.swap(i, j);
        }
        for chunk in order.chunks(cfg.batch.max(1)) {
            grad.iter_mut().for_each(|g| *g = 0.0);
            for &k in chunk {
                net.loss_and_grad(&train[k].inputs, &train[k].targets, &mut grad);
            }
            let scale = 1.0 / chunk.len() as f32;
            grad.iter_mut().for_each(|g| *g *= scale);
            clip_grad_norm(&mut grad, cfg.grad_clip);
            adam.step(net.params_mut(), &grad);
        }
        validation = evaluate(&net, &held_out, candidates.as_deref());
        tick(epoch + 1, validation.0, validation.1);
    }
    let meta = GoalDecoderMeta {
        format_version: FORMAT_VERSION,
        scene: scene.name().into(),
        preset: preset.name().into(),
        pilot: pilot.name().into(),
        input,
        hidden: cfg.hidden,
        output: spec.goal_dim,
        episodes: cfg.episodes,
        epochs: cfg.epochs,
        seed: cfg.seed,
        validation_mse: validation.0,
        validation_nearest: validation.1,
        crate_version: env!("CARGO_PKG_VERSION").into(),
    };
    Ok((net, meta))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_training_predicts_the_pad_better_than_the_mean() {
        let cfg = GoalDecoderTraining {
            episodes: 40,
            epochs: 8,
            batch: 4,
            hidden: 8,
            validation_episodes: 20,
            ..GoalDecoderTraining::default()
        };
        let mut seen = Vec::new();
        let (net, meta) = train_goal_decoder(
            SceneKind::Lander,
            Preset::Paper,
            PilotKind::Optimal,
            cfg,
            |e, mse, _| seen.push((e, mse)),
        )
        .unwrap();
        assert_eq!(seen.len(), 8);
        // Pads are uniform over nine places in [-0.8, 0.8]: always guessing the middle
        // scores their variance, 0.267.
        assert!(meta.validation_mse < 0.2, "{meta:?}");
        assert_eq!(net.sizes(), (14, 8, 1));
        // Same settings, same network.
        let (again, _) = train_goal_decoder(
            SceneKind::Lander,
            Preset::Paper,
            PilotKind::Optimal,
            cfg,
            |_, _, _| {},
        )
        .unwrap();
        assert_eq!(again, net);
    }
}
