//! The copilot's learning machinery: network, optimizer, replay, learner, control sharing.
//!
//! Contract: knows nothing of scenes beyond the observation size and the action
//! factorization; plain f32 arithmetic, identical natively and in the browser.

pub mod adam;
pub mod copilot;
pub mod decoder;
pub mod diffusion;
pub mod dqn;
pub mod encoder;
pub mod history;
pub mod intervention;
mod kernels;
pub mod lstm;
pub mod mlp;
pub mod priority;
pub mod replay;
pub mod sharing;
pub mod weights;

/// Index of the largest value (the first of equal ones).
pub fn argmax(q: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in q.iter().enumerate() {
        if v > q[best] {
            best = i;
        }
    }
    best
}
