//! A learner's whole state as bytes: what a study page stores after each episode so that a
//! reload continues the copilot exactly where it was.
//!
//! Contract: [`Dqn::checkpoint`] then [`Dqn::restore`] on a learner built with the same
//! configuration gives a learner that acts, stores and trains bit for bit as the original
//! would have: the online and target networks, Adam's moments and step, a recurrent
//! encoder's networks and optimizer, every replay slot in storage order with the ring's
//! cursor, the priorities, the generator's state, and the step and update counters. The
//! diagnostics (`take_stats`) are not state and start empty. A checkpoint is checked whole
//! (version, shapes, counts, finiteness, ranges) before anything is replaced, so a refused
//! one leaves the learner as it was. The bytes are postcard, versioned by [`VERSION`].

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::Dqn;
use crate::adam::Adam;
use crate::lstm::Lstm;
use crate::priority::SumTree;
use crate::replay::{Ring, Transition};
use sa_sim::rng::SimRng;

/// Bumped when the layout changes; an older checkpoint is refused, never misread.
pub const VERSION: u32 = 1;

#[derive(Debug, Error, PartialEq)]
pub enum CheckpointError {
    #[error("not a readable learner checkpoint: {0}")]
    Format(String),
    #[error("checkpoint version {found}, this build reads version {VERSION}")]
    Version { found: u32 },
    #[error("the checkpoint does not fit this learner: {0}")]
    Shape(String),
    #[error("the checkpoint holds a non-finite value in {0}")]
    NotFinite(&'static str),
}

#[derive(Serialize, Deserialize)]
struct AdamState {
    m: Vec<f32>,
    v: Vec<f32>,
    t: u64,
}

#[derive(Serialize, Deserialize)]
struct EncoderState {
    online: Vec<f32>,
    target: Vec<f32>,
    adam: AdamState,
}

#[derive(Serialize, Deserialize)]
struct State {
    version: u32,
    q: Vec<f32>,
    target: Vec<f32>,
    adam: AdamState,
    encoder: Option<EncoderState>,
    replay: Vec<Transition>,
    replay_next: usize,
    priorities: Option<(Vec<f64>, f64)>,
    rng: SimRng,
    env_steps: u64,
    updates: u64,
}

fn adam_state(a: &Adam) -> AdamState {
    AdamState {
        m: a.m.clone(),
        v: a.v.clone(),
        t: a.t,
    }
}

fn finite(name: &'static str, v: &[f32]) -> Result<(), CheckpointError> {
    match v.iter().all(|x| x.is_finite()) {
        true => Ok(()),
        false => Err(CheckpointError::NotFinite(name)),
    }
}

fn same_len(name: &str, found: usize, expected: usize) -> Result<(), CheckpointError> {
    match found == expected {
        true => Ok(()),
        false => Err(CheckpointError::Shape(format!(
            "{name} has {found} values, this learner {expected}"
        ))),
    }
}

fn checked_adam(name: &'static str, s: AdamState, like: &Adam) -> Result<Adam, CheckpointError> {
    same_len(name, s.m.len(), like.m.len())?;
    same_len(name, s.v.len(), like.v.len())?;
    finite(name, &s.m)?;
    finite(name, &s.v)?;
    if s.v.iter().any(|&x| x < 0.0) {
        return Err(CheckpointError::Shape(format!(
            "{name}: a second moment is negative"
        )));
    }
    Ok(Adam {
        m: s.m,
        v: s.v,
        t: s.t,
        ..like.clone()
    })
}

fn checked_lstm(
    name: &'static str,
    params: Vec<f32>,
    like: &Lstm,
) -> Result<Lstm, CheckpointError> {
    same_len(name, params.len(), like.params().len())?;
    finite(name, &params)?;
    let (i, h, o) = like.sizes();
    Lstm::from_params(i, h, o, params).ok_or_else(|| CheckpointError::Shape(name.into()))
}

impl Dqn {
    /// The learner's whole state (see the module contract).
    pub fn checkpoint(&self) -> Vec<u8> {
        let (items, next) = self.replay.parts();
        let state = State {
            version: VERSION,
            q: self.q.params().to_vec(),
            target: self.target.params().to_vec(),
            adam: adam_state(&self.adam),
            encoder: self.stage.encoder().map(|e| EncoderState {
                online: e.online.params().to_vec(),
                target: e.target.params().to_vec(),
                adam: adam_state(&e.adam),
            }),
            replay: items.to_vec(),
            replay_next: next,
            priorities: self
                .sampler
                .state()
                .map(|(tree, max)| (tree.nodes().to_vec(), max)),
            rng: self.rng.clone(),
            env_steps: self.env_steps,
            updates: self.updates,
        };
        postcard::to_allocvec(&state).expect("a learner's state serialises")
    }

    /// Replaces this learner's state by a checkpoint's, all or nothing.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), CheckpointError> {
        let s: State =
            postcard::from_bytes(bytes).map_err(|e| CheckpointError::Format(e.to_string()))?;
        if s.version != VERSION {
            return Err(CheckpointError::Version { found: s.version });
        }
        same_len("the online network", s.q.len(), self.q.params().len())?;
        same_len(
            "the target network",
            s.target.len(),
            self.target.params().len(),
        )?;
        finite("the online network", &s.q)?;
        finite("the target network", &s.target)?;
        let adam = checked_adam("Adam's moments", s.adam, &self.adam)?;
        let encoder = match (self.stage.encoder(), s.encoder) {
            (None, None) => None,
            (Some(e), Some(es)) => Some((
                checked_lstm("the online encoder", es.online, &e.online)?,
                checked_lstm("the target encoder", es.target, &e.target)?,
                checked_adam("the encoder's Adam moments", es.adam, &e.adam)?,
            )),
            (Some(_), None) => return Err(CheckpointError::Shape("it has no encoder".into())),
            (None, Some(_)) => {
                return Err(CheckpointError::Shape(
                    "it has an encoder, this learner none".into(),
                ));
            }
        };
        let (dim, n_actions) = (self.input_dim(), self.n_actions());
        for t in &s.replay {
            same_len("a replayed input", t.input.len(), dim)?;
            same_len("a replayed next input", t.next_input.len(), dim)?;
            finite("a replayed input", &t.input)?;
            finite("a replayed next input", &t.next_input)?;
            finite("a replayed reward", &[t.reward])?;
            if t.action as usize >= n_actions {
                return Err(CheckpointError::Shape(format!(
                    "a replayed action {} is outside 0..{n_actions}",
                    t.action
                )));
            }
        }
        let capacity = self.replay.capacity();
        let n_replay = s.replay.len();
        let replay = Ring::from_parts(s.replay, capacity, s.replay_next).ok_or_else(|| {
            CheckpointError::Shape(format!(
                "{n_replay} replay slots and cursor {} do not fit a ring of {capacity}",
                s.replay_next
            ))
        })?;
        let sampler = match (self.sampler.state(), s.priorities) {
            (None, None) => None,
            (Some(_), Some((nodes, max))) => {
                let tree = SumTree::from_nodes(capacity, nodes).ok_or_else(|| {
                    CheckpointError::Shape("its priorities are not a sum tree of the ring".into())
                })?;
                if !(max.is_finite() && max > 0.0) {
                    return Err(CheckpointError::NotFinite("the largest priority"));
                }
                self.sampler.with_state(tree, max)
            }
            _ => {
                return Err(CheckpointError::Shape(
                    "prioritised replay is on in one and off in the other".into(),
                ));
            }
        };
        // Everything checked: replace.
        self.q.params_mut().copy_from_slice(&s.q);
        self.target.params_mut().copy_from_slice(&s.target);
        self.adam = adam;
        if let (Some(e), Some((online, target, adam))) = (self.stage.encoder_mut(), encoder) {
            e.online = online;
            e.target = target;
            e.adam = adam;
        }
        self.replay = replay;
        if let Some(sampler) = sampler {
            self.sampler = sampler;
        }
        self.rng = s.rng;
        self.env_steps = s.env_steps;
        self.updates = s.updates;
        self.sums = Default::default();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dqn::DqnConfig;
    use crate::encoder::Recurrence;

    fn cfg(priority: f32, recurrent: bool) -> DqnConfig {
        DqnConfig {
            hidden: vec![16],
            buffer_size: 50,
            batch_size: 8,
            learning_starts: 10,
            priority_exponent: priority,
            recurrent: recurrent.then_some(Recurrence {
                window: 2,
                hidden: 4,
                stride: 1,
            }),
            ..DqnConfig::default()
        }
    }

    /// Feeds `n` made-up transitions (acting on each, so the generator moves) and trains.
    fn drive(d: &mut Dqn, n: usize, k: u32) {
        let dim = d.input_dim();
        for i in 0..n {
            let x: Vec<f32> = (0..dim)
                .map(|j| ((i * 7 + j * 3 + k as usize) % 11) as f32 / 11.0)
                .collect();
            let a = d.act_epsilon_greedy(&x);
            d.observe(Transition {
                next_input: x.iter().map(|v| 1.0 - v).collect(),
                input: x,
                action: a as u32,
                reward: (i % 3) as f32 - 1.0,
                done: i % 13 == 12,
            });
        }
        d.train(n);
    }

    /// Every variant: a learner restored mid-run ends bit for bit where the uninterrupted
    /// one does (the ring wraps in between: 80 transitions into 50 slots).
    #[test]
    fn a_restored_learner_continues_bit_for_bit() {
        for (priority, recurrent) in [(0.0, false), (0.6, false), (0.0, true)] {
            let c = cfg(priority, recurrent);
            let dim = if recurrent { 3 * 5 } else { 5 };
            let mut a = Dqn::new(dim, 3, c.clone(), 9);
            drive(&mut a, 40, 0);
            let saved = a.checkpoint();
            drive(&mut a, 40, 1);
            let mut b = Dqn::new(dim, 3, c, 1234);
            b.restore(&saved).unwrap();
            drive(&mut b, 40, 1);
            assert_eq!(a.checkpoint(), b.checkpoint(), "p {priority} r {recurrent}");
            assert_eq!(a.updates, b.updates);
        }
    }

    #[test]
    fn a_checkpoint_that_does_not_fit_changes_nothing() {
        let mut a = Dqn::new(5, 3, cfg(0.0, false), 9);
        drive(&mut a, 30, 0);
        let before = a.checkpoint();
        let other = Dqn::new(6, 3, cfg(0.0, false), 9).checkpoint();
        assert!(matches!(a.restore(&other), Err(CheckpointError::Shape(_))));
        let prioritised = Dqn::new(5, 3, cfg(0.6, false), 9).checkpoint();
        assert!(a.restore(&prioritised).is_err());
        assert!(matches!(
            a.restore(b"not one"),
            Err(CheckpointError::Format(_))
        ));
        let mut cut = before.clone();
        cut.truncate(before.len() / 2);
        assert!(a.restore(&cut).is_err());
        assert_eq!(a.checkpoint(), before);
    }
}
