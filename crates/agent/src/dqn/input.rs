//! What the Q network's head reads from a learner's input: the input itself (the paper's
//! feed-forward learner), or the current input beside an LSTM's reading of the window of
//! past inputs (`DqnConfig::recurrent`, see `crate::encoder`).
//!
//! Contract: the update calls this one interface whatever the learner: the head's inputs for
//! a minibatch and for one input, the gradient through the head back into the stage's own
//! parameters, and the stage's share of the anchor, the optimizer step and the target copy.
//! The feed-forward stage has no parameters, so for it each of these is the identity or
//! nothing, and it draws no random number: its learners' streams are those of a learner
//! without this type.

use super::config::DqnConfig;
use crate::encoder::{Encoder, Net};
use crate::mlp::{Mlp, Workspace};

pub(super) enum InputStage {
    Direct,
    Recurrent(Box<Encoder>),
}

/// The buffers the recurrent stage writes its head inputs and gradients into, reused by
/// every update.
#[derive(Default)]
pub(super) struct StageScratch {
    head_inputs: Vec<f32>,
    head_next: Vec<f32>,
    head_next_target: Vec<f32>,
    head_input: Vec<f32>,
    /// The loss's gradient with respect to the head's input, and its hidden-state part.
    d_input: Vec<f32>,
    d_h: Vec<f32>,
}

impl InputStage {
    /// The head's input size for learner inputs of `input_dim` values.
    pub(super) fn head_dim(cfg: &DqnConfig, input_dim: usize) -> usize {
        match cfg.recurrent {
            None => input_dim,
            Some(r) => Self::chunk(cfg, input_dim) + r.hidden,
        }
    }

    fn chunk(cfg: &DqnConfig, input_dim: usize) -> usize {
        let r = cfg.recurrent.expect("a recurrent learner");
        let chunk = input_dim / (1 + r.window);
        assert_eq!(
            r.input_dim(chunk),
            input_dim,
            "a recurrent learner's input is the current input and {} past ones",
            r.window
        );
        chunk
    }

    /// The stage for `cfg`; a recurrent one draws its weights from `next_unit` (after the
    /// head's, so a feed-forward learner's stream is unchanged).
    pub(super) fn new(cfg: &DqnConfig, input_dim: usize, next_unit: impl FnMut() -> f32) -> Self {
        match cfg.recurrent {
            None => InputStage::Direct,
            Some(r) => InputStage::Recurrent(Box::new(Encoder::new(
                Self::chunk(cfg, input_dim),
                r,
                cfg.lr,
                next_unit,
            ))),
        }
    }

    pub(super) fn encoder(&self) -> Option<&Encoder> {
        match self {
            InputStage::Direct => None,
            InputStage::Recurrent(e) => Some(e),
        }
    }

    pub(super) fn encoder_mut(&mut self) -> Option<&mut Encoder> {
        match self {
            InputStage::Direct => None,
            InputStage::Recurrent(e) => Some(e),
        }
    }

    /// The learner's input size, given its head.
    pub(super) fn input_dim(&self, head: &Mlp) -> usize {
        match self {
            InputStage::Direct => head.input_size(),
            InputStage::Recurrent(e) => e.input_dim(),
        }
    }

    /// How many parameters the stage trains (they follow the head's in a gradient).
    pub(super) fn n_params(&self) -> usize {
        self.encoder().map_or(0, |e| e.online.params().len())
    }

    /// The head's input for one learner input.
    pub(super) fn one<'a>(&mut self, input: &'a [f32], s: &'a mut StageScratch) -> &'a [f32] {
        match self {
            InputStage::Direct => input,
            InputStage::Recurrent(e) => {
                e.head_inputs(Net::Online, input, 1, false, &mut s.head_input);
                &s.head_input
            }
        }
    }

    /// The head's inputs for a minibatch of `batch` rows: the current inputs (the online
    /// pass kept for `backward`), the next ones as the online stage reads them, and the next
    /// ones as the target stage does.
    pub(super) fn batch<'a>(
        &mut self,
        inputs: &'a [f32],
        next: &'a [f32],
        batch: usize,
        s: &'a mut StageScratch,
    ) -> (&'a [f32], &'a [f32], &'a [f32]) {
        match self {
            InputStage::Direct => (inputs, next, next),
            InputStage::Recurrent(e) => {
                e.head_inputs(Net::Online, inputs, batch, true, &mut s.head_inputs);
                e.head_inputs(Net::Online, next, batch, false, &mut s.head_next);
                e.head_inputs(Net::Target, next, batch, false, &mut s.head_next_target);
                (&s.head_inputs, &s.head_next, &s.head_next_target)
            }
        }
    }

    /// Backpropagates the loss's gradient at the head's outputs (`d_out`, for the batch of
    /// the last `batch` call) through the head into `head_grad`, and on through this stage
    /// into `own_grad` (`n_params` long).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn backward(
        &mut self,
        head: &Mlp,
        d_out: &[f32],
        batch: usize,
        ws: &mut Workspace,
        head_grad: &mut [f32],
        own_grad: &mut [f32],
        s: &mut StageScratch,
    ) {
        match self {
            InputStage::Direct => head.backward(d_out, ws, head_grad),
            InputStage::Recurrent(e) => {
                head.backward_to_input(d_out, ws, head_grad, &mut s.d_input);
                let (c, w) = (e.chunk, e.head_dim());
                s.d_h.clear();
                for r in 0..batch {
                    s.d_h.extend_from_slice(&s.d_input[r * w + c..(r + 1) * w]);
                }
                e.backward(&s.d_h, own_grad);
            }
        }
    }

    /// Adds the anchor's pull (`k` times the distance from the target stage) to `own_grad`.
    pub(super) fn anchor(&self, k: f32, own_grad: &mut [f32]) {
        if let InputStage::Recurrent(e) = self {
            for ((g, w), w0) in own_grad
                .iter_mut()
                .zip(e.online.params())
                .zip(e.target.params())
            {
                *g += k * (w - w0);
            }
        }
    }

    pub(super) fn set_learning_rate(&mut self, lr: f32) {
        if let InputStage::Recurrent(e) = self {
            e.adam.lr = lr;
        }
    }

    /// One optimizer step on the stage's parameters.
    pub(super) fn step(&mut self, own_grad: &[f32]) {
        if let InputStage::Recurrent(e) = self {
            e.adam.step(e.online.params_mut(), own_grad);
        }
    }

    /// Copies the online stage into the target stage.
    pub(super) fn sync_target(&mut self) {
        if let InputStage::Recurrent(e) = self {
            e.target.params_mut().copy_from_slice(e.online.params());
        }
    }
}
