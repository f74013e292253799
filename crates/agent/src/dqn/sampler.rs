//! Which replay slots a minibatch update learns from: uniformly at random, or in proportion
//! to a priority that grows with the slot's last TD error (prioritised replay, Schaul et al.
//! 2016), with the importance weights that undo that bias as learning goes on.
//!
//! Contract: `stored` is told of every slot the ring fills, `sample` fills a batch's slots
//! (and, when prioritised, their weights, the largest 1), and `learned` is given the batch's
//! TD errors afterwards. The uniform sampler draws exactly what `replay::sample_indices`
//! draws, so the paper's learners' random streams (and the golden hashes) do not depend on
//! this type existing.

use super::config::DqnConfig;
use crate::priority::SumTree;
use crate::replay::sample_indices;
use sa_sim::rng::SimRng;

/// Keeps a transition whose TD error is 0 sampleable.
const PRIORITY_FLOOR: f32 = 1e-3;

pub(super) enum Sampler {
    Uniform,
    /// The sum tree over the replay's slots, and the largest priority given so far (what a
    /// new transition starts with, so each is replayed at least once soon after it is seen).
    Prioritised {
        tree: SumTree,
        max: f64,
        exponent: f32,
        beta_start: f32,
    },
}

impl Sampler {
    pub(super) fn new(cfg: &DqnConfig) -> Self {
        if cfg.priority_exponent > 0.0 {
            Sampler::Prioritised {
                tree: SumTree::new(cfg.buffer_size),
                max: 1.0,
                exponent: cfg.priority_exponent,
                beta_start: cfg.priority_beta,
            }
        } else {
            Sampler::Uniform
        }
    }

    /// The ring has just written slot `slot`.
    pub(super) fn stored(&mut self, slot: usize) {
        if let Sampler::Prioritised { tree, max, .. } = self {
            tree.set(slot, *max);
        }
    }

    /// A batch of `batch` slots of a replay holding `len`, into `idx`; prioritised, their
    /// importance weights into `weights` (left empty when uniform). `progress` is the share
    /// of the run's steps done, in [0, 1]: the weights' exponent anneals from its start to 1
    /// over it.
    pub(super) fn sample(
        &self,
        len: usize,
        batch: usize,
        progress: f32,
        rng: &mut SimRng,
        idx: &mut Vec<usize>,
        weights: &mut Vec<f32>,
    ) {
        weights.clear();
        match self {
            Sampler::Uniform => sample_indices(len, batch, rng, idx),
            Sampler::Prioritised {
                tree, beta_start, ..
            } => {
                tree.sample(batch, rng, idx);
                let beta = f64::from(beta_start + progress * (1.0 - beta_start));
                let (n, total) = (len as f64, tree.total());
                weights.extend(
                    idx.iter()
                        .map(|&i| (n * tree.priority(i) / total).powf(-beta) as f32),
                );
                let top = weights.iter().copied().fold(0.0f32, f32::max);
                if top.is_finite() && top > 0.0 {
                    weights.iter_mut().for_each(|w| *w /= top);
                } else {
                    weights.iter_mut().for_each(|w| *w = 1.0);
                }
            }
        }
    }

    /// The batch `idx` was learned from, with TD errors `td` (one each; prioritised only).
    pub(super) fn learned(&mut self, idx: &[usize], td: &[f32]) {
        if let Sampler::Prioritised {
            tree,
            max,
            exponent,
            ..
        } = self
        {
            for (&i, &err) in idx.iter().zip(td) {
                let priority = f64::from((err.abs() + PRIORITY_FLOOR).powf(*exponent));
                tree.set(i, priority);
                if priority.is_finite() {
                    *max = max.max(priority);
                }
            }
        }
    }

    /// A prioritised sampler's tree and largest priority, for a checkpoint.
    pub(super) fn state(&self) -> Option<(&SumTree, f64)> {
        match self {
            Sampler::Uniform => None,
            Sampler::Prioritised { tree, max, .. } => Some((tree, *max)),
        }
    }

    /// This sampler with a checkpoint's tree and largest priority in place of its own.
    pub(super) fn with_state(&self, tree: SumTree, max: f64) -> Option<Sampler> {
        match self {
            Sampler::Uniform => None,
            Sampler::Prioritised {
                exponent,
                beta_start,
                ..
            } => Some(Sampler::Prioritised {
                tree,
                max,
                exponent: *exponent,
                beta_start: *beta_start,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prioritised() -> Sampler {
        Sampler::new(&DqnConfig {
            priority_exponent: 0.6,
            priority_beta: 0.4,
            buffer_size: 8,
            ..DqnConfig::default()
        })
    }

    #[test]
    fn the_uniform_sampler_draws_what_sample_indices_draws() {
        let s = Sampler::new(&DqnConfig::default());
        let (mut a, mut b, mut w) = (Vec::new(), Vec::new(), Vec::new());
        let (mut r1, mut r2) = (SimRng::new(5), SimRng::new(5));
        s.sample(100, 32, 0.3, &mut r1, &mut a, &mut w);
        sample_indices(100, 32, &mut r2, &mut b);
        assert_eq!(a, b);
        assert!(w.is_empty(), "uniform replay has no importance weights");
        assert_eq!(r1.unit(), r2.unit(), "the same draws were consumed");
    }

    #[test]
    fn a_large_td_error_makes_a_slot_likelier_and_lighter() {
        let mut s = prioritised();
        for slot in 0..8 {
            s.stored(slot);
        }
        s.learned(
            &[0, 1, 2, 3, 4, 5, 6, 7],
            &[0.0, 0.0, 0.0, 9.0, 0.0, 0.0, 0.0, 0.0],
        );
        let (mut idx, mut w) = (Vec::new(), Vec::new());
        s.sample(8, 400, 0.0, &mut SimRng::new(1), &mut idx, &mut w);
        let hits = idx.iter().filter(|&&i| i == 3).count();
        assert!(hits > 300, "slot 3 holds most of the mass: {hits} of 400");
        let (w3, w_other) = (
            w[idx.iter().position(|&i| i == 3).unwrap()],
            w[idx.iter().position(|&i| i != 3).unwrap()],
        );
        assert!(
            w3 < w_other,
            "the likelier slot weighs less: {w3} against {w_other}"
        );
        assert_eq!(w.iter().copied().fold(0.0f32, f32::max), 1.0);
    }

    #[test]
    fn the_weights_exponent_anneals_to_one() {
        let mut s = prioritised();
        for slot in 0..8 {
            s.stored(slot);
        }
        s.learned(&[0, 1], &[4.0, 0.0]);
        let (mut idx, mut w_start, mut w_end) = (Vec::new(), Vec::new(), Vec::new());
        s.sample(8, 64, 0.0, &mut SimRng::new(2), &mut idx, &mut w_start);
        s.sample(8, 64, 1.0, &mut SimRng::new(2), &mut idx, &mut w_end);
        let spread = |w: &[f32]| w.iter().copied().fold(1.0f32, f32::min);
        assert!(
            spread(&w_end) < spread(&w_start),
            "full correction weighs the likely slot less"
        );
    }
}
