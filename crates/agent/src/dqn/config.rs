//! The learner's hyperparameters: one serialisable struct, its presets, and the ranges a
//! learner can run with.
//!
//! Contract: [`DqnConfig::validate`] refuses, naming the field, any value that would make
//! training hang, divide by zero or produce non-finite weights; the presets pass it.

use serde::{Deserialize, Serialize};

use crate::encoder::Recurrence;
use sa_sim::Preset;
use sa_sim::error::OutOfRange;

/// Hyperparameters: [`DqnConfig::paper_hyperparameters`] are the authors' (reference
/// section 3); the defaults differ in two, for stability.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DqnConfig {
    pub hidden: Vec<usize>,
    pub lr: f32,
    pub gamma: f32,
    pub buffer_size: usize,
    pub batch_size: usize,
    /// No update before the replay holds this many transitions.
    pub learning_starts: usize,
    /// Copy the online network into the target network every this many updates, or
    /// environment steps (see `target_period`).
    pub target_update: u64,
    /// What `target_update` counts.
    pub target_period: TargetPeriod,
    /// Learning rate at the end of `total_steps`, reached linearly from `lr` (`None`: `lr`
    /// throughout).
    pub lr_end: Option<f32>,
    pub grad_clip: f32,
    pub huber_delta: f32,
    /// Epsilon-greedy exploration: from `eps_start` to `eps_end` linearly over the first
    /// `eps_fraction` of `total_steps` environment steps.
    pub eps_start: f32,
    pub eps_end: f32,
    pub eps_fraction: f32,
    pub total_steps: u64,
    /// With alpha > 0 (control sharing explores), the share of steps on which a uniformly
    /// random action is executed anyway, so that no action's value is left untested in the
    /// states the pilot flies through (0: the paper's).
    pub sharing_epsilon: f32,
    /// Pulls the online weights toward the target network's, adding `anchor * (w - w_target)`
    /// to each weight's gradient (L2-SP). With a target that never moves (fine-tuning a
    /// network trained elsewhere) that is the network it started from: the copilot adapts
    /// where its data says so and keeps the pretrained skill elsewhere. 0: off (the paper's).
    pub anchor: f32,
    /// Proportional prioritised replay (Schaul et al.): a transition is sampled with
    /// probability proportional to (|TD error| + 1e-3)^`priority_exponent`, new ones at the
    /// largest priority seen. 0: uniform sampling (the paper's; nothing else changes then, no
    /// extra random number is drawn).
    pub priority_exponent: f32,
    /// Importance-sampling correction for prioritised replay, rising linearly to 1 over
    /// `total_steps`: each sample's loss is weighted by (N P(i))^-beta over the batch's
    /// largest such weight.
    pub priority_beta: f32,
    /// A recurrent copilot: an LSTM reads a window of past inputs and its hidden state joins
    /// the current input at the Q network (see `crate::encoder`). `None`: the paper's
    /// feed-forward network on the current input alone.
    pub recurrent: Option<Recurrence>,
}

impl Default for DqnConfig {
    /// The authors' hyperparameters except two, which keep long runs from collapsing
    /// (measured in `docs/results.md`, "A copilot that does not diverge"): Adam's learning
    /// rate is 1e-4, not 1e-3 (at 1e-3 a noisy-pilot copilot collapses after a few hundred
    /// episodes, its Q magnitudes jumping eightfold), and the Huber threshold is
    /// 100, not 1 (with +-100 terminal rewards a threshold of 1 makes the loss an absolute
    /// error, which fits the median return rather than the mean: a crash that happens less
    /// than half the time from a state does not lower its value, and with the laggy pilot the
    /// TD error grows all run long). The learning rate then falls linearly to 1e-5 over the
    /// first `total_steps` (500,000) environment steps and stays there: at a constant 1e-4 a
    /// laggy-pilot copilot run for 3,000 episodes kept fitting rare states (a lander shooting
    /// upward) to values 133 above the most any return from them can be, in 0.35% of the
    /// states it acted in, and its crash rate drifted up by 0.14; with the decay the largest
    /// excess was +4 and the drift 0.02 (`cargo bench --bench soak`). A 500-episode run sees
    /// 150,000-350,000 steps, so its rate ends at 4e-5 to 7e-5.
    /// [`DqnConfig::paper_hyperparameters`] has the paper's.
    fn default() -> Self {
        DqnConfig {
            lr: 1e-4,
            lr_end: Some(1e-5),
            huber_delta: 100.0,
            ..DqnConfig::paper_hyperparameters()
        }
    }
}

impl DqnConfig {
    /// The authors' hyperparameters exactly (reference section 3).
    pub fn paper_hyperparameters() -> Self {
        DqnConfig {
            hidden: vec![64, 64],
            lr: 1e-3,
            gamma: 0.99,
            buffer_size: 50_000,
            batch_size: 32,
            learning_starts: 1000,
            target_update: 1500,
            target_period: TargetPeriod::Updates,
            lr_end: None,
            grad_clip: 10.0,
            huber_delta: 1.0,
            eps_start: 1.0,
            eps_end: 0.02,
            eps_fraction: 0.1,
            total_steps: 500_000,
            sharing_epsilon: 0.0,
            anchor: 0.0,
            priority_exponent: 0.0,
            priority_beta: 0.4,
            recurrent: None,
        }
    }

    /// The learner for fine-tuning a network trained elsewhere (a copilot warm-started from
    /// the optimal pilot): that network's own loss (Huber 1, as it was trained), a learning
    /// rate ten times below the default, a target that never moves from the starting
    /// weights, and an anchor of 1 toward them. Measured (docs/results.md, "Goal decoding"):
    /// fine-tuned with the defaults, or with the paper's hyperparameters, a warm start loses
    /// most of its help within a few hundred episodes; without the anchor it still ended
    /// below the untrained warm start (laggy 0.728 success against 0.758, seeds 0-9); with
    /// it, above (0.764; anchor chosen on seeds 1000-1003).
    pub fn fine_tuning() -> Self {
        DqnConfig {
            lr: 1e-5,
            huber_delta: 1.0,
            target_period: TargetPeriod::Never,
            anchor: 1.0,
            ..DqnConfig::paper_hyperparameters()
        }
    }

    /// The learner of a preset: the paper's preset uses the stable defaults (see
    /// [`Default`]), the authors' preset their hyperparameters exactly, the target period
    /// counted in environment steps as their loop counts it.
    pub fn for_preset(preset: Preset) -> Self {
        match preset {
            Preset::Paper => DqnConfig::default(),
            Preset::Authors => DqnConfig {
                target_period: TargetPeriod::EnvSteps,
                ..DqnConfig::paper_hyperparameters()
            },
        }
    }
}

/// What the target network's period counts. With NFQI (updates only at the end of an
/// episode, as many as it had steps) the two are close once learning starts; the authors'
/// loop counts environment steps and copies mid-episode, so the copy holds the network as of
/// the last episode's end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TargetPeriod {
    #[default]
    Updates,
    EnvSteps,
    /// Never copied: the target keeps the weights the learner started with. For fine-tuning
    /// a warm start, whose targets then stay the starting network's own values (see
    /// [`DqnConfig::fine_tuning`]).
    Never,
}

/// A hyperparameter outside the range a learner can run with.
pub type ConfigError = OutOfRange;

/// The largest replay a learner takes (10 million transitions).
pub const MAX_BUFFER: usize = 10_000_000;

impl DqnConfig {
    /// Refuses what a learner cannot run with, naming the first field at fault.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let finite_in = |field: &str, v: f32, lo: f32, hi: f32, range: &str| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(OutOfRange::new(field, range, v))
            }
        };
        let positive = |field: &str, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(OutOfRange::new(field, "finite and above 0", v))
            }
        };
        let at_least_one = |field: &str, v: u64| {
            if v >= 1 {
                Ok(())
            } else {
                Err(OutOfRange::new(field, "at least 1", v))
            }
        };
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return Err(OutOfRange::new(
                "hidden",
                "one or more layer sizes, each at least 1",
                format!("{:?}", self.hidden),
            ));
        }
        positive("lr", self.lr)?;
        if let Some(end) = self.lr_end {
            positive("lr_end", end)?;
        }
        finite_in("gamma", self.gamma, 0.0, 1.0, "in [0, 1]")?;
        at_least_one("batch_size", self.batch_size as u64)?;
        if !(self.batch_size..=MAX_BUFFER).contains(&self.buffer_size) {
            return Err(OutOfRange::new(
                "buffer_size",
                format!(
                    "in {}..={MAX_BUFFER} (at least batch_size)",
                    self.batch_size
                ),
                self.buffer_size,
            ));
        }
        at_least_one("target_update", self.target_update)?;
        positive("grad_clip", self.grad_clip)?;
        positive("huber_delta", self.huber_delta)?;
        for (field, v) in [
            ("eps_start", self.eps_start),
            ("eps_end", self.eps_end),
            ("eps_fraction", self.eps_fraction),
            ("sharing_epsilon", self.sharing_epsilon),
            ("priority_beta", self.priority_beta),
        ] {
            finite_in(field, v, 0.0, 1.0, "in [0, 1]")?;
        }
        at_least_one("total_steps", self.total_steps)?;
        finite_in(
            "anchor",
            self.anchor,
            0.0,
            f32::MAX,
            "finite and at least 0",
        )?;
        finite_in(
            "priority_exponent",
            self.priority_exponent,
            0.0,
            1.0,
            "in [0, 1]",
        )?;
        if let Some(r) = self.recurrent {
            // Bounds that keep one update's memory and time sane in a page.
            for (field, v, max) in [
                ("recurrent.window", r.window, 64),
                ("recurrent.hidden", r.hidden, 256),
                ("recurrent.stride", r.stride, 50),
            ] {
                if !(1..=max).contains(&v) {
                    return Err(OutOfRange::new(field, format!("in 1..={max}"), v));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_is_valid_and_round_trips_through_json() {
        for cfg in [
            DqnConfig::default(),
            DqnConfig::paper_hyperparameters(),
            DqnConfig::fine_tuning(),
            DqnConfig::for_preset(Preset::Authors),
        ] {
            cfg.validate().unwrap();
            let json = serde_json::to_string(&cfg).unwrap();
            assert_eq!(serde_json::from_str::<DqnConfig>(&json).unwrap(), cfg);
        }
    }

    #[test]
    fn a_value_no_learner_runs_with_is_refused_by_name() {
        let bad = |f: fn(&mut DqnConfig)| {
            let mut c = DqnConfig::default();
            f(&mut c);
            c.validate().unwrap_err().to_string()
        };
        assert!(bad(|c| c.lr = 0.0).starts_with("lr must be"));
        assert!(bad(|c| c.gamma = 1.5).starts_with("gamma must be in [0, 1]"));
        assert!(bad(|c| c.eps_end = f32::NAN).starts_with("eps_end"));
        assert!(bad(|c| c.batch_size = 0).starts_with("batch_size"));
        assert!(bad(|c| c.buffer_size = 8).starts_with("buffer_size must be in 32..="));
        assert!(
            bad(|c| c.recurrent = Some(Recurrence {
                hidden: 16,
                window: 0,
                stride: 1
            }))
            .starts_with("recurrent.window must be in 1..=64")
        );
        assert!(bad(|c| c.hidden = vec![64, 0]).starts_with("hidden"));
        assert!(bad(|c| c.target_update = 0).starts_with("target_update"));
        let unknown = r#"{"hidden":[64],"learning_rate":1}"#;
        assert!(serde_json::from_str::<DqnConfig>(unknown).is_err());
    }
}
