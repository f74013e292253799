//! Drawing: scene state -> triangles ([`draw`], pure) -> pixels ([`gpu`], wgpu), into a
//! browser canvas or, natively, an offscreen texture ([`offscreen`]).
//!
//! Contract: the renderer only reads a [`sa_sim::SceneView`]; the caller owns the loop.
//! Text, menus and panels are HTML, never drawn here.

pub mod draw;
pub mod fpv;
pub mod gpu;
#[cfg(not(target_arch = "wasm32"))]
pub mod offscreen;

pub use draw::{Exhaust, Frame, draw, draw_belief};
pub use gpu::Renderer;
/// The camera is the scene's choice, so the study can name it without the renderer.
pub use sa_sim::camera::{Camera, UnknownView};

use sa_sim::SceneView;

/// A frame of `view` through `camera` (the map where the scene has no such camera).
pub fn draw_through(
    camera: Camera,
    view: &SceneView,
    exhaust: Option<&Exhaust>,
    width: u32,
    height: u32,
) -> Frame {
    match (camera, view) {
        (Camera::Fpv, SceneView::Quadrotor(q)) => fpv::draw(q, width, height),
        _ => draw(view, exhaust, width, height),
    }
}
