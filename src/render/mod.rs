//! Drawing: scene state -> triangles ([`draw`], pure) -> pixels ([`gpu`], wgpu), into a
//! browser canvas or, natively, an offscreen texture ([`offscreen`]).
//!
//! Contract: the renderer only reads a [`crate::sim::SceneView`]; the caller owns the loop.
//! Text, menus and panels are HTML, never drawn here.

pub mod draw;
pub mod gpu;
#[cfg(not(target_arch = "wasm32"))]
pub mod offscreen;

pub use draw::{Exhaust, Frame, draw, draw_belief};
pub use gpu::Renderer;
