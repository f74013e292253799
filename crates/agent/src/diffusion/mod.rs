//! The diffusion copilot: a denoising diffusion model of the expert's action given the
//! observation, without the goal (Yoneda, Sun, Yang, Stadie and Walter, "To the Noise and
//! Back: Diffusion for Shared Autonomy", RSS 2023), in the project's own network code.
//!
//! Contract.
//! - The model is over an action's *components* scaled to [-1, 1] (value `v` of a dimension
//!   with `n` values is `-1 + 2v / (n - 1)`): for the lander `(steer, main)`, whose corners are
//!   the six discrete actions; for the quadrotor its three dimensions. [`encode`] and
//!   [`nearest`] map between an action and its point; the discrete game executes the nearest
//!   action to the denoised point.
//! - A schedule of `K` steps with betas on a sigmoid from `beta_min` to `beta_max` (the
//!   released code's: 50 steps, 1e-4 to 0.26). The network predicts the noise `eps` from
//!   `[normalised observation; x_t; time features]` (the 2023 code instead diffuses the
//!   observation with the action and writes it back at every step; here it is an input).
//! - [`DiffusionPolicy::assist`] at level `gamma` in [0, 1]: `k = round(gamma K)`; the
//!   pilot's point is diffused forward to step `k` in one draw and denoised back through
//!   steps `k - 1 .. 0` (DDPM ancestral sampling, no noise added at the last step), then
//!   clipped to [-1, 1]. `gamma = 0` returns the pilot's point unchanged, `gamma = 1` samples
//!   the expert's action from pure noise.
//! - The noise of a tick is drawn from a generator seeded by the model's `sample_seed`, the
//!   observation's bits and the pilot's point: the copilot is a pure function of what it sees,
//!   so a page that reloads, the native rehearsal and a replay make the same choice, and no
//!   generator state has to be saved.
//! - Plain f32 through [`Mlp`] (the same kernels as the Q networks) and libm for the schedule
//!   and the normal draws: bit-identical natively and in wasm32.

mod file;
mod train;

pub use file::{DiffusionMeta, FORMAT_VERSION as DIFFUSION_FORMAT_VERSION, load, save};
pub use train::{Demonstrations, TrainConfig, TrainReport, train};

use serde::{Deserialize, Serialize};

use super::mlp::{Mlp, Workspace};
use sa_sim::error::OutOfRange;
use sa_sim::rng::SimRng;
use sa_sim::{ActionSpace, SceneKind, Throttle};

/// The sinusoidal time features appended to the network's input.
pub const TIME_FEATURES: usize = 8;

/// The model's shape and schedule, saved with its weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffusionConfig {
    /// `K`, the steps of the schedule.
    pub steps: usize,
    pub beta_min: f32,
    pub beta_max: f32,
    /// Hidden layer widths of the noise network.
    pub hidden: Vec<usize>,
}

impl Default for DiffusionConfig {
    /// The released code's schedule (50 steps, sigmoid betas 1e-4 to 0.26); two hidden layers
    /// of 256 (a model of 128 x 128, trained the same way, helped the laggy pilot less on the
    /// tuning seeds), small enough that a tick's 25 denoising steps stay far inside a frame
    /// in the browser.
    fn default() -> Self {
        DiffusionConfig {
            steps: 50,
            beta_min: 1e-4,
            beta_max: 0.26,
            hidden: vec![256, 256],
        }
    }
}

/// The noise schedule: `beta_t`, `alpha_t = 1 - beta_t` and `alpha_bar_t = prod alpha`.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    pub beta: Vec<f32>,
    pub alpha: Vec<f32>,
    pub alpha_bar: Vec<f32>,
}

impl Schedule {
    /// Sigmoid betas over `linspace(-6, 6, K)`, computed in f64 with libm, then rounded.
    pub fn sigmoid(steps: usize, beta_min: f32, beta_max: f32) -> Schedule {
        let mut s = Schedule {
            beta: Vec::with_capacity(steps),
            alpha: Vec::with_capacity(steps),
            alpha_bar: Vec::with_capacity(steps),
        };
        let mut bar = 1.0f64;
        for t in 0..steps {
            let x = if steps > 1 {
                -6.0 + 12.0 * t as f64 / (steps - 1) as f64
            } else {
                0.0
            };
            let sig = 1.0 / (1.0 + libm::exp(-x));
            let beta = sig * f64::from(beta_max - beta_min) + f64::from(beta_min);
            bar *= 1.0 - beta;
            s.beta.push(beta as f32);
            s.alpha.push((1.0 - beta) as f32);
            s.alpha_bar.push(bar as f32);
        }
        s
    }
}

/// A point's value in one action dimension of `n` values, in [-1, 1].
fn level(v: u8, n: usize) -> f32 {
    if n <= 1 {
        0.0
    } else {
        -1.0 + 2.0 * f32::from(v) / (n - 1) as f32
    }
}

/// The point a discrete action stands for (see the module contract).
pub fn encode(space: &ActionSpace, action: usize) -> Vec<f32> {
    space
        .components(action)
        .iter()
        .zip(space.dims)
        .map(|(&v, d)| level(v, d.values.len()))
        .collect()
}

/// The discrete action nearest to `x` (squared distance; the lower index of equal ones).
pub fn nearest(space: &ActionSpace, x: &[f32]) -> usize {
    let mut best = (0, f32::INFINITY);
    for a in 0..space.len() {
        let d: f32 = encode(space, a)
            .iter()
            .zip(x)
            .map(|(c, v)| (c - v) * (c - v))
            .sum();
        if d < best.1 {
            best = (a, d);
        }
    }
    best.0
}

/// The lander's point `(steer, main)` of a continuous throttle (Gymnasium's continuous
/// lander: main off at or below 0, lateral off within 0.5): the corners are those of
/// [`encode`], so a discrete pilot and a throttle pilot are diffused the same way.
pub fn throttle_point(t: Throttle) -> [f32; 2] {
    [t.lateral.clamp(-1.0, 1.0), t.main.clamp(-1.0, 1.0)]
}

/// The throttle a lander point stands for: the continuous scene executes the denoised point
/// itself, not its nearest corner.
pub fn point_throttle(x: &[f32]) -> Throttle {
    Throttle {
        main: x[1],
        lateral: x[0],
    }
}

/// The time features of step `t` of `k`: sines and cosines at four frequencies.
fn time_features(t: usize, steps: usize, out: &mut Vec<f32>) {
    let u = (t as f64 + 0.5) / steps as f64;
    for i in 0..TIME_FEATURES / 2 {
        let f = core::f64::consts::PI * f64::from(1u32 << i);
        out.push(libm::sin(u * f) as f32);
        out.push(libm::cos(u * f) as f32);
    }
}

/// One standard normal draw (Box-Muller with libm, so every platform draws the same).
pub(crate) fn normal(rng: &mut SimRng) -> f32 {
    let u1 = f64::from(rng.unit()).max(1e-7);
    let u2 = f64::from(rng.unit());
    (libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(2.0 * core::f64::consts::PI * u2)) as f32
}

/// The one range check of a diffusion level, for every place a person gives one (a URL, a
/// study file, the CLI, Python), worded as every other range check.
pub fn check_gamma(gamma: f32) -> Result<f32, OutOfRange> {
    if (0.0..=1.0).contains(&gamma) {
        Ok(gamma)
    } else {
        Err(OutOfRange::new("gamma", "in [0, 1]", gamma))
    }
}

/// A trained diffusion copilot for one scene.
#[derive(Clone)]
pub struct DiffusionPolicy {
    pub(crate) net: Mlp,
    pub cfg: DiffusionConfig,
    pub(crate) schedule: Schedule,
    pub scene: SceneKind,
    /// Per-observation normalisation, from the demonstrations.
    pub(crate) obs_mean: Vec<f32>,
    pub(crate) obs_std: Vec<f32>,
    /// Seeds every tick's noise (with the tick's observation and pilot point).
    pub sample_seed: u64,
    /// What the model is, for records ("the shipped lander diffusion copilot").
    pub source: String,
    ws: Workspace,
    row: Vec<f32>,
}

impl DiffusionPolicy {
    /// An untrained model for `scene` (weights from `seed`), observation normalisation
    /// `obs_mean` / `obs_std`.
    pub fn new(
        scene: SceneKind,
        cfg: DiffusionConfig,
        obs_mean: Vec<f32>,
        obs_std: Vec<f32>,
        seed: u64,
    ) -> DiffusionPolicy {
        let spec = scene.spec();
        let mut rng = SimRng::new(seed ^ 0xd1ff_u64);
        let net = Mlp::new(&Self::sizes(scene, &cfg), || rng.unit());
        assert_eq!(obs_mean.len(), spec.obs_dim);
        assert_eq!(obs_std.len(), spec.obs_dim);
        Self::from_parts(scene, cfg, net, obs_mean, obs_std, seed, String::new())
    }

    pub(crate) fn from_parts(
        scene: SceneKind,
        cfg: DiffusionConfig,
        net: Mlp,
        obs_mean: Vec<f32>,
        obs_std: Vec<f32>,
        sample_seed: u64,
        source: String,
    ) -> DiffusionPolicy {
        DiffusionPolicy {
            schedule: Schedule::sigmoid(cfg.steps, cfg.beta_min, cfg.beta_max),
            net,
            cfg,
            scene,
            obs_mean,
            obs_std,
            sample_seed,
            source,
            ws: Workspace::default(),
            row: Vec::new(),
        }
    }

    /// The noise network's layer sizes for a scene: `[obs + action + time, hidden.., action]`.
    pub fn sizes(scene: SceneKind, cfg: &DiffusionConfig) -> Vec<usize> {
        let spec = scene.spec();
        let act = spec.actions.dims.len();
        let mut s = vec![spec.obs_dim + act + TIME_FEATURES];
        s.extend(&cfg.hidden);
        s.push(act);
        s
    }

    pub fn action_dim(&self) -> usize {
        self.scene.spec().actions.dims.len()
    }

    pub fn params(&self) -> &[f32] {
        self.net.params()
    }

    /// Appends one network input row for `obs`, the noisy point `x` and step `t`.
    pub(crate) fn push_row(
        obs: &[f32],
        mean: &[f32],
        std: &[f32],
        x: &[f32],
        t: usize,
        steps: usize,
        out: &mut Vec<f32>,
    ) {
        out.extend(obs.iter().zip(mean).zip(std).map(|((o, m), s)| (o - m) / s));
        out.extend_from_slice(x);
        time_features(t, steps, out);
    }

    /// The seed of a tick's noise: the model's seed mixed with the observation's and the
    /// point's bits (FNV-1a), so equal inputs draw equal noise.
    fn tick_seed(&self, obs: &[f32], point: &[f32]) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64 ^ self.sample_seed;
        for v in obs.iter().chain(point) {
            for b in v.to_bits().to_le_bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
        h
    }

    /// The pilot's point diffused to level `gamma` and denoised back, conditioned on `obs`
    /// (see the module contract).
    pub fn assist(&mut self, obs: &[f32], pilot: &[f32], gamma: f32) -> Vec<f32> {
        self.assist_draws(obs, pilot, gamma, 1).swap_remove(0)
    }

    /// `draws` independent denoisings of the pilot's point in one batch (each row's noise
    /// from the tick's generator in turn), so the network runs once per step for all. The
    /// rules act on one draw, as the 2023 paper does: five, voted, helped the noisy pilot on
    /// the tuning seeds but cost five times the page's work per tick (docs/results.md).
    pub fn assist_draws(
        &mut self,
        obs: &[f32],
        pilot: &[f32],
        gamma: f32,
        draws: usize,
    ) -> Vec<Vec<f32>> {
        let k = (gamma.clamp(0.0, 1.0) * self.cfg.steps as f32).round() as usize;
        if k == 0 {
            return vec![pilot.to_vec(); draws];
        }
        let d = pilot.len();
        let mut rng = SimRng::new(self.tick_seed(obs, pilot));
        let ab = self.schedule.alpha_bar[k - 1];
        let (a, s) = (ab.sqrt(), (1.0 - ab).sqrt());
        let mut x: Vec<f32> = (0..draws)
            .flat_map(|_| {
                pilot
                    .iter()
                    .map(|p| a * p + s * normal(&mut rng))
                    .collect::<Vec<_>>()
            })
            .collect();
        for t in (0..k).rev() {
            self.row.clear();
            for row in x.chunks_exact(d) {
                Self::push_row(
                    obs,
                    &self.obs_mean,
                    &self.obs_std,
                    row,
                    t,
                    self.cfg.steps,
                    &mut self.row,
                );
            }
            let eps = self.net.forward(&self.row, draws, &mut self.ws);
            let (alpha, beta, bar) = (
                self.schedule.alpha[t],
                self.schedule.beta[t],
                self.schedule.alpha_bar[t],
            );
            let factor = beta / (1.0 - bar).sqrt();
            let inv = 1.0 / alpha.sqrt();
            for (xi, e) in x.iter_mut().zip(eps) {
                *xi = inv * (*xi - factor * e);
            }
            if t > 0 {
                let sigma = beta.sqrt();
                for xi in x.iter_mut() {
                    *xi += sigma * normal(&mut rng);
                }
            }
        }
        x.chunks_exact(d)
            .map(|r| r.iter().map(|v| v.clamp(-1.0, 1.0)).collect())
            .collect()
    }

    /// The continuous lander's executed throttle: the pilot's throttle assisted at `gamma`.
    pub fn act_throttle(&mut self, obs: &[f32], pilot: Throttle, gamma: f32) -> Throttle {
        debug_assert_eq!(self.scene, SceneKind::Lander);
        point_throttle(&self.assist(obs, &throttle_point(pilot), gamma))
    }

    /// The executed discrete action: the pilot's action's point, assisted at `gamma`, and
    /// the nearest action to the result.
    pub fn act(&mut self, obs: &[f32], pilot: usize, gamma: f32) -> usize {
        let space = self.scene.spec().actions;
        let point = encode(space, pilot);
        let x = self.assist(obs, &point, gamma);
        nearest(space, &x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::lander::PAPER_ACTIONS;

    #[test]
    fn every_action_is_its_own_nearest_point() {
        for space in [&PAPER_ACTIONS, SceneKind::Quadrotor.spec().actions] {
            for a in 0..space.len() {
                assert_eq!(nearest(space, &encode(space, a)), a);
            }
        }
        // The lander: (steer, main), steer left / none / right at -1 / 0 / 1.
        assert_eq!(encode(&PAPER_ACTIONS, 0), vec![-1.0, -1.0]);
        assert_eq!(encode(&PAPER_ACTIONS, 4), vec![0.0, 1.0]);
        assert_eq!(nearest(&PAPER_ACTIONS, &[0.2, 0.1]), 4);
    }

    #[test]
    fn the_schedule_is_the_released_codes_sigmoid() {
        let s = Schedule::sigmoid(50, 1e-4, 0.26);
        assert!((s.beta[0] - (1e-4 + 0.2599 * 0.002_472_6)).abs() < 1e-6);
        assert!((s.beta[49] - (1e-4 + 0.2599 * 0.997_527)).abs() < 1e-5);
        assert!(s.alpha_bar.windows(2).all(|w| w[1] < w[0]));
        assert!(s.alpha_bar[49] < 1e-3, "pure noise at the end");
    }

    fn policy() -> DiffusionPolicy {
        let d = SceneKind::Lander.spec().obs_dim;
        DiffusionPolicy::new(
            SceneKind::Lander,
            DiffusionConfig::default(),
            vec![0.0; d],
            vec![1.0; d],
            3,
        )
    }

    #[test]
    fn gamma_zero_keeps_the_pilot_and_equal_inputs_draw_equal_noise() {
        let mut p = policy();
        let obs = [0.1, 0.9, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0];
        for a in 0..6 {
            assert_eq!(p.act(&obs, a, 0.0), a);
        }
        let x = p.assist(&obs, &[1.0, -1.0], 0.6);
        assert_eq!(p.assist(&obs, &[1.0, -1.0], 0.6), x, "a pure function");
        assert!(x.iter().all(|v| (-1.0..=1.0).contains(v)));
        assert!(check_gamma(1.5).is_err() && check_gamma(f32::NAN).is_err());
        // Several draws in one batch: as many points, each in range, not all the same.
        let xs = p.assist_draws(&obs, &[1.0, -1.0], 0.6, 4);
        assert_eq!(xs.len(), 4);
        assert!(xs.iter().flatten().all(|v| (-1.0..=1.0).contains(v)));
        assert!(xs.windows(2).any(|w| w[0] != w[1]));
        assert_eq!(
            p.assist_draws(&obs, &[1.0, -1.0], 0.0, 2),
            vec![vec![1.0, -1.0]; 2]
        );
    }
}
