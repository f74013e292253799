//! One learner split in two, so that training never runs where the copilot flies: an *actor*
//! (a [`crate::copilot::Copilot`], on the page's main thread) acts and stores each episode's
//! transitions, and a [`Learner`] (in a worker) takes them in and trains.
//!
//! Contract: the pair behaves bit for bit as one learner would. At an episode's end the
//! actor hands over an [`Experience`]: the transitions it stored, in order, and its
//! generator as acting left it. The learner stores the same transitions (so its replay,
//! step count and target network are what the actor's would be), takes the generator,
//! trains, and answers with an [`ActingState`]: what acting reads (the online network, a
//! recurrent encoder's online network, the generator) and the update count. The actor takes
//! it in and flies the next episode as a learner that had trained itself would. Its own
//! target network, optimizer and priorities go stale and are never read: only the learner's
//! checkpoint is the copilot's state. Both messages are checked whole before anything
//! changes (shapes, finiteness, and that each follows the other's step count), so a corrupt
//! or out-of-order message is refused and changes nothing. The bytes are postcard.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::{Dqn, DqnConfig};
use crate::replay::Transition;
use sa_sim::rng::SimRng;

/// What an actor's episode gives its learner.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Experience {
    pub transitions: Vec<Transition>,
    rng: SimRng,
    /// The actor's step count after storing them.
    env_steps: u64,
}

/// What a learner's training gives its actor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActingState {
    q: Vec<f32>,
    encoder: Option<Vec<f32>>,
    rng: SimRng,
    env_steps: u64,
    updates: u64,
}

/// How to build a learner of an actor's shape (a checkpoint then gives it its state).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnerSpec {
    pub cfg: DqnConfig,
    pub input_dim: usize,
    pub n_actions: usize,
}

#[derive(Debug, Error, PartialEq)]
pub enum SplitError {
    #[error("not a readable message of the copilot's learner: {0}")]
    Format(String),
    #[error("the message does not fit this copilot: {0}")]
    Shape(String),
    #[error("the message holds a non-finite value in {0}")]
    NotFinite(&'static str),
    #[error(
        "the message is out of step: it follows {found} environment steps, this side has {expected}"
    )]
    OutOfStep { expected: u64, found: u64 },
    #[error(transparent)]
    Checkpoint(#[from] super::checkpoint::CheckpointError),
}

fn decode<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, SplitError> {
    postcard::from_bytes(bytes).map_err(|e| SplitError::Format(e.to_string()))
}

fn encode<T: Serialize>(t: &T) -> Vec<u8> {
    postcard::to_allocvec(t).expect("a learner's message serialises")
}

fn finite(name: &'static str, v: &[f32]) -> Result<(), SplitError> {
    match v.iter().all(|x| x.is_finite()) {
        true => Ok(()),
        false => Err(SplitError::NotFinite(name)),
    }
}

fn same_len(name: &str, found: usize, expected: usize) -> Result<(), SplitError> {
    match found == expected {
        true => Ok(()),
        false => Err(SplitError::Shape(format!(
            "{name} has {found} values, this copilot {expected}"
        ))),
    }
}

impl Experience {
    pub fn to_bytes(&self) -> Vec<u8> {
        encode(self)
    }
    pub fn from_bytes(bytes: &[u8]) -> Result<Experience, SplitError> {
        decode(bytes)
    }
}

impl ActingState {
    pub fn to_bytes(&self) -> Vec<u8> {
        encode(self)
    }
    pub fn from_bytes(bytes: &[u8]) -> Result<ActingState, SplitError> {
        decode(bytes)
    }
    pub fn updates(&self) -> u64 {
        self.updates
    }
}

impl LearnerSpec {
    pub fn to_bytes(&self) -> Vec<u8> {
        encode(self)
    }
    pub fn from_bytes(bytes: &[u8]) -> Result<LearnerSpec, SplitError> {
        decode(bytes)
    }
}

impl Dqn {
    pub(crate) fn spec(&self) -> LearnerSpec {
        LearnerSpec {
            cfg: self.cfg.clone(),
            input_dim: self.input_dim(),
            n_actions: self.n_actions(),
        }
    }

    /// The actor's side of an episode's end: `transitions` are what it stored since the
    /// last hand-over.
    pub(crate) fn experience(&self, transitions: Vec<Transition>) -> Experience {
        Experience {
            transitions,
            rng: self.rng.clone(),
            env_steps: self.env_steps,
        }
    }

    /// The learner's side: stores the actor's transitions and takes its generator.
    fn absorb(&mut self, e: Experience) -> Result<(), SplitError> {
        let expected = self.env_steps + e.transitions.len() as u64;
        if e.env_steps != expected {
            return Err(SplitError::OutOfStep {
                expected,
                found: e.env_steps,
            });
        }
        for t in &e.transitions {
            same_len("a transition's input", t.input.len(), self.input_dim())?;
            same_len(
                "a transition's next input",
                t.next_input.len(),
                self.input_dim(),
            )?;
            finite("a transition", &t.input)?;
            finite("a transition", &t.next_input)?;
            if !t.reward.is_finite() {
                return Err(SplitError::NotFinite("a reward"));
            }
            if t.action as usize >= self.n_actions() {
                return Err(SplitError::Shape(format!(
                    "action {} of {} actions",
                    t.action,
                    self.n_actions()
                )));
            }
        }
        for t in e.transitions {
            self.observe(t);
        }
        self.rng = e.rng;
        Ok(())
    }

    pub(crate) fn acting_state(&self) -> ActingState {
        ActingState {
            q: self.q.params().to_vec(),
            encoder: self.stage.encoder().map(|e| e.online.params().to_vec()),
            rng: self.rng.clone(),
            env_steps: self.env_steps,
            updates: self.updates,
        }
    }

    /// The actor's side of training's end, all or nothing.
    pub(crate) fn take_acting_state(&mut self, s: ActingState) -> Result<(), SplitError> {
        if s.env_steps != self.env_steps {
            return Err(SplitError::OutOfStep {
                expected: self.env_steps,
                found: s.env_steps,
            });
        }
        same_len("the online network", s.q.len(), self.q.params().len())?;
        finite("the online network", &s.q)?;
        match (&s.encoder, self.stage.encoder()) {
            (None, None) => {}
            (Some(p), Some(e)) => {
                same_len("the encoder", p.len(), e.online.params().len())?;
                finite("the encoder", p)?;
            }
            _ => {
                return Err(SplitError::Shape(
                    "the encoder is not this copilot's".into(),
                ));
            }
        }
        self.q.params_mut().copy_from_slice(&s.q);
        if let (Some(p), Some(e)) = (s.encoder, self.stage.encoder_mut()) {
            e.online.params_mut().copy_from_slice(&p);
        }
        self.rng = s.rng;
        self.updates = s.updates;
        Ok(())
    }
}

/// The training half (see the module contract).
pub struct Learner {
    dqn: Dqn,
    /// The mean loss of the last [`Learner::train`]'s updates (none when it made none), for
    /// the researcher's panel: the actor, which made no update, has none of its own.
    last_loss: Option<f32>,
}

impl Learner {
    /// A learner of `spec`'s shape with the state of `checkpoint` (an actor's
    /// [`crate::copilot::Copilot::checkpoint`], or an earlier [`Learner::checkpoint`]).
    pub fn new(spec: LearnerSpec, checkpoint: &[u8]) -> Result<Learner, SplitError> {
        spec.cfg
            .validate()
            .map_err(|e| SplitError::Shape(e.to_string()))?;
        let mut dqn = Dqn::new(spec.input_dim, spec.n_actions, spec.cfg, 0);
        dqn.restore(checkpoint)?;
        Ok(Learner {
            dqn,
            last_loss: None,
        })
    }

    /// Takes in an episode and makes `updates` minibatch updates (none before the replay
    /// holds `learning_starts` transitions, as one learner would), then says what the actor
    /// flies with next. A refused message changes nothing.
    pub fn train(&mut self, e: Experience, updates: usize) -> Result<ActingState, SplitError> {
        self.dqn.absorb(e)?;
        self.last_loss = self.dqn.train(updates);
        Ok(self.dqn.acting_state())
    }

    pub fn last_loss(&self) -> Option<f32> {
        self.last_loss
    }

    /// The whole state, as [`Dqn::checkpoint`]: what the page stores.
    pub fn checkpoint(&self) -> Vec<u8> {
        self.dqn.checkpoint()
    }

    pub fn updates(&self) -> u64 {
        self.dqn.updates
    }

    /// The divergence figures of the updates since the last call.
    pub fn take_stats(&mut self) -> super::LearnStats {
        self.dqn.take_stats()
    }
}
