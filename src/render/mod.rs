//! Drawing: scene state -> triangles ([`draw`], pure) -> pixels ([`gpu`], wgpu), into a
//! browser canvas or, natively, an offscreen texture ([`offscreen`]).
//!
//! Contract: the renderer only reads a [`crate::sim::SceneView`]; the caller owns the loop.
//! Text, menus and panels are HTML, never drawn here.

pub mod draw;
pub mod fpv;
pub mod gpu;
#[cfg(not(target_arch = "wasm32"))]
pub mod offscreen;

pub use draw::{Exhaust, Frame, draw, draw_belief};
pub use gpu::Renderer;

use crate::sim::{SceneKind, SceneView};

/// How a scene is shown: the map (the lander's side view, the quadrotor's room from above,
/// for demos and debugging) or, for the quadrotor, the drone's own camera as the paper's
/// participants saw it. `top` / `fpv` in URLs and study files.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Camera {
    #[default]
    Top,
    Fpv,
}

impl Camera {
    /// A scene's camera when none is asked for: the quadrotor's is its own (as in the paper).
    pub fn default_for(scene: SceneKind) -> Camera {
        match scene {
            SceneKind::Lander => Camera::Top,
            SceneKind::Quadrotor => Camera::Fpv,
        }
    }

    /// Whether the scene can be shown so (the lander has no first-person camera).
    pub fn fits(self, scene: SceneKind) -> bool {
        self == Camera::Top || scene == SceneKind::Quadrotor
    }

    pub fn name(self) -> &'static str {
        match self {
            Camera::Top => "top",
            Camera::Fpv => "fpv",
        }
    }
}

/// A view name no camera has.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("'{0}' is not a view (top or fpv)")]
pub struct UnknownView(pub String);

impl std::str::FromStr for Camera {
    type Err = UnknownView;
    fn from_str(s: &str) -> Result<Camera, UnknownView> {
        match s {
            "top" => Ok(Camera::Top),
            "fpv" => Ok(Camera::Fpv),
            _ => Err(UnknownView(s.to_string())),
        }
    }
}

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
