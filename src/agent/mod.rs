//! The copilot's learning machinery: network, optimizer, replay, learner, control sharing.
//!
//! Contract: knows nothing of scenes beyond the observation size and the action
//! factorization; plain f32 arithmetic, identical natively and in the browser.

pub mod adam;
pub mod copilot;
pub mod dqn;
pub mod mlp;
pub mod replay;
pub mod sharing;
pub mod weights;
