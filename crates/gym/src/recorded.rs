//! An environment whose state can be taken as data and put back: what Python's `pickle`,
//! `copy.deepcopy` and Gymnasium's subprocess vector envs need.
//!
//! Contract: [`Recorded`] behaves exactly as the environment it wraps (the same episodes for
//! the same seeds, the same unseeded seed stream), and keeps beside it the seed stream, the
//! running episode's seed and the actions stepped in it: a [`Snapshot`]. [`Recorded::restore`]
//! replays that episode on a freshly built environment of the same arguments. The core is
//! deterministic, so the replay is the episode bit for bit (the scene, a simulated pilot's
//! state, a decoder's belief), and the copy then continues exactly as the original would.
//! Replaying costs at most one episode of steps; nothing outside the running episode is
//! kept, so the snapshot stays small however long the environment has run.

use serde::{Deserialize, Serialize};

use super::{GymEnv, GymError, GymStep, Seeds};
use sa_sim::SceneView;

/// The state a copy of an environment needs.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// The stream later unseeded resets draw from (`None` before the first seeded reset).
    pub seeds: Seeds,
    /// The running episode's seed and the actions stepped in it (`None` before any reset).
    pub episode: Option<(u64, Vec<u32>)>,
    /// A continuous environment's throttles stepped in the running episode, as the bits of
    /// each `f32` so that a text format carries them exactly.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub throttles: Vec<[u32; 2]>,
}

pub struct Recorded<E: GymEnv> {
    inner: E,
    state: Snapshot,
}

impl<E: GymEnv> Recorded<E> {
    pub fn new(inner: E) -> Self {
        Recorded {
            inner,
            state: Snapshot::default(),
        }
    }
}

impl<E: GymEnv> GymEnv for Recorded<E> {
    fn snapshot(&self) -> Option<Snapshot> {
        Some(self.state.clone())
    }

    /// Replays `s` on this environment, which must be freshly built with the arguments of
    /// the one `s` was taken from. An action the replay refuses means it was not.
    fn restore(&mut self, s: &Snapshot) -> Result<(), GymError> {
        let foreign = |e: GymError| {
            GymError::Config(format!(
                "the saved state does not replay on this environment ({e}): it was taken \
                 from one built with other arguments"
            ))
        };
        if let Some((seed, actions)) = &s.episode {
            self.inner.reset(Some(*seed))?;
            for &a in actions {
                self.inner.step(i64::from(a)).map_err(foreign)?;
            }
            for t in &s.throttles {
                self.inner
                    .step_throttle(t.map(f32::from_bits))
                    .map_err(foreign)?;
            }
        } else if !s.throttles.is_empty() {
            return Err(foreign(GymError::ResetNeeded));
        }
        self.state = s.clone();
        Ok(())
    }
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    fn n_actions(&self) -> usize {
        self.inner.n_actions()
    }
    fn obs_bounds(&self) -> Vec<[f32; 2]> {
        self.inner.obs_bounds()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, GymError> {
        // The seed is drawn here, from a stream seeded as the inner environment's would be,
        // so the episodes are the ones the inner environment alone would play.
        let mut seeds = self.state.seeds.clone();
        let seed = seeds.next(seed)?;
        let obs = self.inner.reset(Some(seed))?;
        self.state = Snapshot {
            seeds,
            episode: Some((seed, Vec::new())),
            throttles: Vec::new(),
        };
        Ok(obs)
    }
    fn step(&mut self, action: i64) -> Result<GymStep, GymError> {
        let s = self.inner.step(action)?;
        if let Some((_, actions)) = &mut self.state.episode {
            // The inner environment took it, so it is an index of the action space.
            actions.push(action as u32);
        }
        Ok(s)
    }
    fn continuous(&self) -> bool {
        self.inner.continuous()
    }
    fn step_throttle(&mut self, throttle: [f32; 2]) -> Result<GymStep, GymError> {
        let s = self.inner.step_throttle(throttle)?;
        self.state.throttles.push(throttle.map(f32::to_bits));
        Ok(s)
    }
    fn episode_seed(&self) -> u64 {
        self.inner.episode_seed()
    }
    fn goal(&self) -> Vec<f32> {
        self.inner.goal()
    }
    fn pilot_action(&self) -> Option<usize> {
        self.inner.pilot_action()
    }
    fn view(&self) -> SceneView {
        self.inner.view()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assisted::Assisted;
    use crate::{Bare, SceneId, SceneOptions};
    use sa_episode::pilots::PilotKind;
    use sa_episode::pilots::decoding::DecoderKind;
    use sa_sim::Preset;
    use sa_sim::rng::SimRng;

    type Maker = Box<dyn Fn() -> Box<dyn GymEnv>>;

    fn envs() -> Vec<(&'static str, Maker)> {
        let opts = SceneOptions::default();
        vec![
            (
                "gym lander",
                Box::new(move || {
                    Box::new(Recorded::new(Bare::new(SceneId::GymLander, &opts).unwrap()))
                }),
            ),
            (
                "assisted lander, lstm",
                Box::new(move || {
                    Box::new(Recorded::new(
                        Assisted::new(
                            SceneId::Lander(Preset::Paper),
                            &opts,
                            PilotKind::Laggy,
                            DecoderKind::Lstm,
                            3.0,
                        )
                        .unwrap(),
                    ))
                }),
            ),
        ]
    }

    /// Plays `n` steps of random actions from `rng`, resetting unseeded at each end; the
    /// observations and rewards, as bits.
    fn play(e: &mut dyn GymEnv, rng: &mut SimRng, n: usize) -> Vec<u32> {
        let mut out = Vec::new();
        for _ in 0..n {
            let a = rng.int_inclusive(0, e.n_actions() as i64 - 1);
            let s = e.step(a).unwrap();
            out.extend(s.obs.iter().map(|v| v.to_bits()));
            out.push(s.reward.to_bits());
            if s.terminated || s.truncated {
                out.extend(e.reset(None).unwrap().iter().map(|v| v.to_bits()));
            }
        }
        out
    }

    #[test]
    fn wrapping_changes_no_episode_and_no_unseeded_seed() {
        let opts = SceneOptions::default();
        let mut bare = Bare::new(SceneId::GymLander, &opts).unwrap();
        let mut rec = Recorded::new(Bare::new(SceneId::GymLander, &opts).unwrap());
        assert_eq!(bare.reset(Some(9)).unwrap(), rec.reset(Some(9)).unwrap());
        let (mut r1, mut r2) = (SimRng::new(1), SimRng::new(1));
        assert_eq!(
            play(&mut bare, &mut r1, 1500),
            play(&mut rec, &mut r2, 1500)
        );
        assert_eq!(bare.episode_seed(), rec.episode_seed());
    }

    #[test]
    fn a_restored_copy_continues_bit_for_bit_across_episodes() {
        for (name, make) in envs() {
            let mut a = make();
            a.reset(Some(4)).unwrap();
            let mut rng = SimRng::new(2);
            play(a.as_mut(), &mut rng, 300);
            // The snapshot through JSON, as Python pickles it.
            let json = serde_json::to_string(&a.snapshot().unwrap()).unwrap();
            let s: Snapshot = serde_json::from_str(&json).unwrap();
            let mut b = make();
            b.restore(&s).unwrap();
            let (mut ra, mut rb) = (rng.clone(), rng);
            assert_eq!(
                play(a.as_mut(), &mut ra, 2000),
                play(b.as_mut(), &mut rb, 2000),
                "{name}"
            );
        }
    }

    #[test]
    fn a_fresh_snapshot_restores_to_a_fresh_environment_and_a_foreign_one_is_refused() {
        let mut fresh =
            Recorded::new(Bare::new(SceneId::GymLander, &SceneOptions::default()).unwrap());
        fresh.restore(&Snapshot::default()).unwrap();
        assert_eq!(fresh.snapshot(), Some(Snapshot::default()));
        assert_eq!(fresh.step(0).unwrap_err(), GymError::NotReset);
        // Six actions of the paper's lander replayed on Gymnasium's four-action lander.
        let foreign = Snapshot {
            seeds: Seeds::default(),
            episode: Some((1, vec![5, 5, 5])),
            throttles: Vec::new(),
        };
        let mut r = Recorded::new(Bare::new(SceneId::GymLander, &SceneOptions::default()).unwrap());
        let e = r.restore(&foreign).unwrap_err();
        assert!(e.to_string().contains("other arguments"), "{e}");
    }
}
