//! The paper's simulated pilots, for either scene.
//!
//! Contract: a [`Pilot`] sees the observation and the private goal and picks an action of
//! the scene's space; it keeps whatever memory it needs (the laggy pilot's last action) and
//! draws randomness only from the generator seeded by `reset`.

use super::Pilot;
use sa_sim::ActionSpace;
use sa_sim::rng::SimRng;

/// Always the no-op.
pub struct NonePilot {
    pub noop: usize,
}

impl Pilot for NonePilot {
    fn reset(&mut self, _seed: u64) {}
    fn act(&mut self, _obs: &[f32], _goal: &[f32], _space: &ActionSpace) -> usize {
        self.noop
    }
    fn name(&self) -> String {
        "none".into()
    }
}

/// The lander's sensor pilot: fires the side engine toward the pad when it is more than 0.1
/// (normalised) away, never the main engine.
pub struct SensorPilot;

impl Pilot for SensorPilot {
    fn reset(&mut self, _seed: u64) {}
    fn act(&mut self, obs: &[f32], goal: &[f32], space: &ActionSpace) -> usize {
        let d = goal[0] - obs[0];
        let steer = if d < -0.1 {
            0
        } else if d > 0.1 {
            2
        } else {
            1
        };
        space.find(&[steer, 0]).unwrap_or(0)
    }
    fn name(&self) -> String {
        "sensor".into()
    }
}

/// Repeats its previous action with probability `repeat`, otherwise asks the inner pilot.
pub struct LaggyPilot<P> {
    pub inner: P,
    pub repeat: f32,
    last: Option<usize>,
    rng: SimRng,
}

impl<P: Pilot> LaggyPilot<P> {
    /// The paper's lag: repeat with probability 0.85.
    pub fn new(inner: P, repeat: f32) -> Self {
        LaggyPilot {
            inner,
            repeat,
            last: None,
            rng: SimRng::new(0),
        }
    }
}

impl<P: Pilot> Pilot for LaggyPilot<P> {
    fn reset(&mut self, seed: u64) {
        self.rng = SimRng::new(seed ^ 0x1a66);
        self.last = None;
        self.inner.reset(seed);
    }
    fn act(&mut self, obs: &[f32], goal: &[f32], space: &ActionSpace) -> usize {
        // The inner pilot is asked every tick so that its own state stays current.
        let fresh = self.inner.act(obs, goal, space);
        let a = match self.last {
            Some(prev) if self.rng.unit() < self.repeat => prev,
            _ => fresh,
        };
        self.last = Some(a);
        a
    }
    fn name(&self) -> String {
        format!("laggy({})", self.inner.name())
    }
}

/// How the noisy pilot corrupts actions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Noise {
    /// With probability epsilon, a uniformly random action (the paper's).
    EpsilonGreedy(f32),
    /// Each action dimension independently replaced by a different random value with the
    /// given probability (the authors' code: 0.15 per dimension for the lander).
    PerDimension(f32),
}

pub struct NoisyPilot<P> {
    pub inner: P,
    pub noise: Noise,
    rng: SimRng,
}

impl<P: Pilot> NoisyPilot<P> {
    pub fn new(inner: P, noise: Noise) -> Self {
        NoisyPilot {
            inner,
            noise,
            rng: SimRng::new(0),
        }
    }
}

impl<P: Pilot> Pilot for NoisyPilot<P> {
    fn reset(&mut self, seed: u64) {
        self.rng = SimRng::new(seed ^ 0x4015e);
        self.inner.reset(seed);
    }
    fn act(&mut self, obs: &[f32], goal: &[f32], space: &ActionSpace) -> usize {
        let a = self.inner.act(obs, goal, space);
        match self.noise {
            Noise::EpsilonGreedy(eps) => {
                if self.rng.unit() < eps {
                    self.rng.int_inclusive(0, space.len() as i64 - 1) as usize
                } else {
                    a
                }
            }
            Noise::PerDimension(p) => {
                let mut c = space.components(a).to_vec();
                for (d, dim) in space.dims.iter().enumerate() {
                    let n = dim.values.len() as i64;
                    if n > 1 && self.rng.unit() < p {
                        // A different value of this dimension, uniformly.
                        let shift = self.rng.int_inclusive(1, n - 1);
                        c[d] = ((c[d] as i64 + shift) % n) as u8;
                    }
                }
                space.find(&c).unwrap_or(a)
            }
        }
    }
    fn name(&self) -> String {
        format!("noisy({})", self.inner.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::lander::PAPER_ACTIONS;

    /// A pilot that cycles through the actions, to see what the wrappers do to it.
    struct Cycle(usize);
    impl Pilot for Cycle {
        fn reset(&mut self, _seed: u64) {
            self.0 = 0;
        }
        fn act(&mut self, _o: &[f32], _g: &[f32], space: &ActionSpace) -> usize {
            self.0 = (self.0 + 1) % space.len();
            self.0
        }
        fn name(&self) -> String {
            "cycle".into()
        }
    }

    #[test]
    fn sensor_pilot_steers_toward_the_pad_and_never_fires_main() {
        let mut p = SensorPilot;
        let obs = [0.0f32; 8];
        assert_eq!(
            PAPER_ACTIONS.components(p.act(&obs, &[-0.5], &PAPER_ACTIONS)),
            [0, 0]
        );
        assert_eq!(
            PAPER_ACTIONS.components(p.act(&obs, &[0.5], &PAPER_ACTIONS)),
            [2, 0]
        );
        assert_eq!(p.act(&obs, &[0.05], &PAPER_ACTIONS), 1);
    }

    #[test]
    fn laggy_pilot_repeats_at_the_set_rate() {
        let mut p = LaggyPilot::new(Cycle(0), 0.85);
        p.reset(3);
        let mut prev = p.act(&[], &[], &PAPER_ACTIONS);
        let mut repeats = 0;
        for _ in 0..10_000 {
            let a = p.act(&[], &[], &PAPER_ACTIONS);
            repeats += u32::from(a == prev);
            prev = a;
        }
        // A fresh cycle action can equal the previous one 1 time in 6.
        let expected = 0.85 + 0.15 / 6.0;
        assert!(
            (repeats as f32 / 10_000.0 - expected).abs() < 0.02,
            "{repeats}"
        );
    }

    #[test]
    fn noisy_pilot_corrupts_at_the_set_rate_and_is_seeded() {
        let run = |seed| {
            let mut p = NoisyPilot::new(Cycle(0), Noise::EpsilonGreedy(0.3));
            p.reset(seed);
            (0..6000)
                .map(|_| p.act(&[], &[], &PAPER_ACTIONS))
                .collect::<Vec<_>>()
        };
        let a = run(1);
        assert_eq!(a, run(1));
        let changed = a
            .iter()
            .enumerate()
            .filter(|(i, x)| **x != (i + 1) % 6)
            .count();
        // Corrupted 30% of the time, and a random action differs 5 times in 6.
        assert!((changed as f32 / 6000.0 - 0.25).abs() < 0.03, "{changed}");
    }

    #[test]
    fn per_dimension_noise_changes_only_the_chosen_dimensions() {
        let mut p = NoisyPilot::new(NonePilot { noop: 1 }, Noise::PerDimension(0.15));
        p.reset(2);
        let (mut steer, mut main) = (0, 0);
        for _ in 0..10_000 {
            let c = PAPER_ACTIONS.components(p.act(&[], &[], &PAPER_ACTIONS));
            steer += u32::from(c[0] != 1);
            main += u32::from(c[1] != 0);
        }
        assert!((steer as f32 / 1e4 - 0.15).abs() < 0.02);
        assert!((main as f32 / 1e4 - 0.15).abs() < 0.02);
    }
}
