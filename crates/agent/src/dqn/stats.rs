//! What a learner's updates looked like, for watching divergence, and what its replay
//! holds.
//!
//! Contract: collecting these draws no random number and changes no weight, so training is
//! the same with or without a reader.

use crate::replay::{Ring, Transition};

/// What the updates since the last `Dqn::take_stats` looked like: the figures to watch
/// for divergence (Q growing past any possible return, TD errors and gradients growing with
/// it). Collecting them draws no random number, so training is the same with or without a
/// reader.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct LearnStats {
    pub updates: u64,
    /// Largest and smallest Q(s, a) of a sampled transition's taken action.
    pub max_q: f32,
    pub min_q: f32,
    /// Mean over sampled transitions of |Q(s, a)|.
    pub mean_abs_q: f32,
    /// Largest |target| (reward + discounted bootstrap).
    pub max_abs_target: f32,
    pub mean_abs_td: f32,
    /// Mean and largest gradient norm before clipping, and the share of updates clipped.
    pub mean_grad_norm: f32,
    pub max_grad_norm: f32,
    pub clipped: f32,
    /// Share of sampled transitions that were terminal.
    pub terminal: f32,
}

/// What a learner's replay holds (`Dqn::replay_summary`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ReplaySummary {
    pub len: usize,
    pub terminal_negative: f32,
    pub terminal_zero: f32,
    pub terminal_positive: f32,
    pub mean_reward: f32,
}

/// Running sums behind [`LearnStats`], added to by each update.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct StatSums {
    pub updates: u64,
    pub samples: u64,
    pub max_q: f32,
    pub min_q: f32,
    pub sum_abs_q: f64,
    pub max_abs_target: f32,
    pub sum_abs_td: f64,
    pub sum_grad: f64,
    pub max_grad: f32,
    pub clipped: u64,
    pub terminal: u64,
}

impl StatSums {
    /// The figures these sums make.
    pub fn stats(self) -> LearnStats {
        let s = self;
        let n = s.samples.max(1) as f64;
        let u = s.updates.max(1) as f64;
        LearnStats {
            updates: s.updates,
            max_q: if s.samples > 0 { s.max_q } else { 0.0 },
            min_q: if s.samples > 0 { s.min_q } else { 0.0 },
            mean_abs_q: (s.sum_abs_q / n) as f32,
            max_abs_target: s.max_abs_target,
            mean_abs_td: (s.sum_abs_td / n) as f32,
            mean_grad_norm: (s.sum_grad / u) as f32,
            max_grad_norm: s.max_grad,
            clipped: (s.clipped as f64 / u) as f32,
            terminal: (s.terminal as f64 / n) as f32,
        }
    }
}

impl ReplaySummary {
    /// Terminal transitions with a negative, zero and positive reward as shares of all,
    /// and the mean reward.
    pub fn of(replay: &Ring<Transition>) -> ReplaySummary {
        let n = replay.len().max(1) as f64;
        let mut r = ReplaySummary::default();
        let mut sum = 0.0f64;
        for i in 0..replay.len() {
            let t = replay.get(i);
            sum += f64::from(t.reward);
            if t.done {
                match t.reward.partial_cmp(&0.0) {
                    Some(core::cmp::Ordering::Less) => r.terminal_negative += 1.0,
                    Some(core::cmp::Ordering::Greater) => r.terminal_positive += 1.0,
                    _ => r.terminal_zero += 1.0,
                }
            }
        }
        r.terminal_negative /= n as f32;
        r.terminal_zero /= n as f32;
        r.terminal_positive /= n as f32;
        r.mean_reward = (sum / n) as f32;
        r.len = replay.len();
        r
    }
}
