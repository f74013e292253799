//! Model-free shared autonomy via deep reinforcement learning (Reddy, Dragan, Levine).
//!
//! Layers, each using only those above it in this list: `sim` (the scenes), `shipped` (the
//! trained networks in `assets/`), `agent` (the
//! copilot's learning), `pilots`, `episode` (the one step every caller uses), `gym`
//! (Gymnasium's semantics over it, for the Python package), `stats`,
//! `study` (protocol, records, analysis), `experiments`, `render`, `game` (the page's game
//! without the page), and on wasm32 `web` (the page).

pub mod agent;
pub mod base64;
pub mod episode;
pub mod error;
pub mod experiments;
#[cfg(not(target_arch = "wasm32"))]
pub mod files;
pub mod game;
pub mod golden;
pub mod gym;
pub mod pilots;
#[cfg(not(target_arch = "wasm32"))]
pub mod plot;
#[cfg(not(target_arch = "wasm32"))]
pub mod receiver;
pub mod render;
pub mod shipped;
pub mod sim;
pub mod stats;
pub mod study;
#[cfg(target_arch = "wasm32")]
pub mod web;
