//! Model-free shared autonomy via deep reinforcement learning (Reddy, Dragan, Levine):
//! the simulation core, pilots and, on the web, the game and the study.

pub mod agent;
pub mod base64;
pub mod experiments;
pub mod game;
pub mod pilots;
pub mod protocol;
pub mod render;
pub mod sim;
pub mod study;
#[cfg(target_arch = "wasm32")]
pub mod web;
