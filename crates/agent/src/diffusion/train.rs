//! Training the diffusion copilot on demonstrations: the noise-prediction loss of DDPM
//! (`|eps - eps_theta(x_t, t | obs)|^2`, `t` uniform over the schedule, drawn in symmetric
//! pairs `t, K - 1 - t` as the released code does), Adam with global gradient clipping at 1.0,
//! the learning rate decayed linearly to a tenth over the run (the released code keeps it
//! constant and averages weights instead).
//!
//! Contract: `train` is a pure function of the demonstrations, the config and its seed; the
//! observation normalisation is the demonstrations' mean and standard deviation.

use serde::{Deserialize, Serialize};

use super::{DiffusionConfig, DiffusionPolicy, Schedule, normal};
use crate::adam::{Adam, clip_grad_norm};
use crate::mlp::Workspace;
use sa_sim::SceneKind;
use sa_sim::rng::SimRng;

/// Pairs of an observation (goal hidden) and the expert's action as a point in [-1, 1]
/// (`super::encode`), row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Demonstrations {
    pub obs: Vec<f32>,
    pub points: Vec<f32>,
    pub obs_dim: usize,
    pub action_dim: usize,
    /// Episodes the pairs came from.
    pub episodes: u32,
}

impl Demonstrations {
    pub fn new(obs_dim: usize, action_dim: usize) -> Self {
        Demonstrations {
            obs_dim,
            action_dim,
            ..Default::default()
        }
    }

    pub fn len(&self) -> usize {
        self.obs.len() / self.obs_dim.max(1)
    }

    pub fn is_empty(&self) -> bool {
        self.obs.is_empty()
    }

    pub fn push(&mut self, obs: &[f32], point: &[f32]) {
        debug_assert_eq!(obs.len(), self.obs_dim);
        debug_assert_eq!(point.len(), self.action_dim);
        self.obs.extend_from_slice(obs);
        self.points.extend_from_slice(point);
    }

    /// Per-dimension mean and standard deviation (at least 1e-3) of the observations.
    pub fn normalisation(&self) -> (Vec<f32>, Vec<f32>) {
        let n = self.len().max(1) as f64;
        let mut mean = vec![0.0f64; self.obs_dim];
        let mut sq = vec![0.0f64; self.obs_dim];
        for row in self.obs.chunks_exact(self.obs_dim) {
            for (i, &v) in row.iter().enumerate() {
                mean[i] += f64::from(v);
                sq[i] += f64::from(v) * f64::from(v);
            }
        }
        let m: Vec<f32> = mean.iter().map(|s| (s / n) as f32).collect();
        let s: Vec<f32> = sq
            .iter()
            .zip(&mean)
            .map(|(q, s)| {
                let mu = s / n;
                (libm::sqrt((q / n - mu * mu).max(0.0)) as f32).max(1e-3)
            })
            .collect();
        (m, s)
    }
}

/// How a diffusion copilot is trained, in one documented struct.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Minibatch updates.
    pub updates: u64,
    /// Pairs per minibatch.
    pub batch: usize,
    /// Adam's learning rate at the start; it falls linearly to a tenth of this at the end.
    pub lr: f32,
    /// Global gradient-norm clip.
    pub clip: f32,
    /// Seeds the initial weights, the minibatches and the noise.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            updates: 40_000,
            batch: 256,
            lr: 1e-3,
            clip: 1.0,
            seed: 0,
        }
    }
}

/// What training did: the mean loss of each stretch of `updates / 10` updates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    pub updates: u64,
    pub pairs: usize,
    pub loss_curve: Vec<f32>,
}

/// Trains a fresh model for `scene` on `demos`; `progress` sees the update count and the
/// last stretch's mean loss after each tenth of the run.
pub fn train(
    scene: SceneKind,
    model: DiffusionConfig,
    demos: &Demonstrations,
    cfg: &TrainConfig,
    mut progress: impl FnMut(u64, f32),
) -> (DiffusionPolicy, TrainReport) {
    let (mean, std) = demos.normalisation();
    let mut policy = DiffusionPolicy::new(scene, model, mean, std, cfg.seed);
    policy.sample_seed = cfg.seed;
    let n = demos.len();
    assert!(n > 0, "no demonstrations to train on");
    let (od, ad) = (demos.obs_dim, demos.action_dim);
    let steps = policy.cfg.steps;
    let sched: Schedule = policy.schedule.clone();
    let mut adam = Adam::new(policy.net.params().len(), cfg.lr);
    let mut rng = SimRng::new(cfg.seed ^ 0x7a1e);
    let mut ws = Workspace::default();
    let mut grad = vec![0.0f32; policy.net.params().len()];
    let (mut input, mut target, mut x) = (Vec::new(), Vec::new(), vec![0.0f32; ad]);
    let mut d_out = vec![0.0f32; cfg.batch * ad];
    let stretch = (cfg.updates / 10).max(1);
    let (mut sum, mut count) = (0.0f64, 0u64);
    let mut curve = Vec::new();
    for u in 0..cfg.updates {
        input.clear();
        target.clear();
        let mut t = 0usize;
        for b in 0..cfg.batch {
            let i = rng.int_inclusive(0, n as i64 - 1) as usize;
            t = if b % 2 == 0 {
                rng.int_inclusive(0, steps as i64 - 1) as usize
            } else {
                steps - 1 - t
            };
            let ab = sched.alpha_bar[t];
            let (a, s) = (ab.sqrt(), (1.0 - ab).sqrt());
            for (d, xd) in x.iter_mut().enumerate() {
                let e = normal(&mut rng);
                target.push(e);
                *xd = a * demos.points[i * ad + d] + s * e;
            }
            DiffusionPolicy::push_row(
                &demos.obs[i * od..(i + 1) * od],
                &policy.obs_mean,
                &policy.obs_std,
                &x,
                t,
                steps,
                &mut input,
            );
        }
        let out = policy.net.forward(&input, cfg.batch, &mut ws);
        let scale = 2.0 / (cfg.batch * ad) as f32;
        let mut loss = 0.0f64;
        for ((d, &o), &e) in d_out.iter_mut().zip(out).zip(&target) {
            let r = o - e;
            loss += f64::from(r * r);
            *d = scale * r;
        }
        grad.iter_mut().for_each(|g| *g = 0.0);
        policy.net.backward(&d_out, &mut ws, &mut grad);
        clip_grad_norm(&mut grad, cfg.clip);
        adam.lr = cfg.lr * (1.0 - 0.9 * u as f32 / cfg.updates.max(1) as f32);
        adam.step(policy.net.params_mut(), &grad);
        sum += loss / (cfg.batch * ad) as f64;
        count += 1;
        if (u + 1) % stretch == 0 || u + 1 == cfg.updates {
            let m = (sum / count as f64) as f32;
            curve.push(m);
            progress(u + 1, m);
            (sum, count) = (0.0, 0);
        }
    }
    let report = TrainReport {
        updates: cfg.updates,
        pairs: n,
        loss_curve: curve,
    };
    (policy, report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diffusion::encode;
    use sa_sim::lander::PAPER_ACTIONS;

    /// An expert that fires the main engine below height 0.5 and steers toward x = 0, with
    /// no goal: the model learns it, so denoising from pure noise returns its action.
    #[test]
    fn a_model_trained_on_a_state_dependent_expert_samples_its_actions() {
        let spec = SceneKind::Lander.spec();
        let mut demos = Demonstrations::new(spec.obs_dim, 2);
        let mut rng = SimRng::new(5);
        let expert = |o: &[f32]| {
            let steer = if o[0] < -0.3 {
                2
            } else if o[0] > 0.3 {
                0
            } else {
                1
            };
            let main = u8::from(o[1] < 0.5);
            PAPER_ACTIONS.find(&[steer, main]).unwrap()
        };
        for _ in 0..4000 {
            let mut o = vec![0.0; spec.obs_dim];
            o[0] = rng.uniform(-1.0, 1.0);
            o[1] = rng.uniform(0.0, 1.0);
            demos.push(&o, &encode(&PAPER_ACTIONS, expert(&o)));
        }
        let cfg = TrainConfig {
            updates: 1500,
            ..TrainConfig::default()
        };
        let model = DiffusionConfig {
            steps: 20,
            hidden: vec![64, 64],
            ..DiffusionConfig::default()
        };
        let (mut p, report) = train(SceneKind::Lander, model, &demos, &cfg, |_, _| {});
        assert!(report.loss_curve.last() < report.loss_curve.first());
        let mut right = 0;
        let probes = 200;
        for i in 0..probes {
            let mut o = vec![0.0; spec.obs_dim];
            o[0] = -0.9 + 1.8 * (i as f32 / probes as f32);
            o[1] = if i % 2 == 0 { 0.1 } else { 0.9 };
            // From the wrong corner, fully diffused.
            let a = p.act(&o, 0, 1.0);
            right += usize::from(a == expert(&o));
        }
        assert!(right * 10 >= probes * 8, "{right} of {probes} right");
        // And a pilot already doing the expert's action mostly keeps it at a low level.
        let o = [0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(p.act(&o, 4, 0.2), 4);
    }
}
