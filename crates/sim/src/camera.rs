//! How a scene is shown, named by study files and URLs (`top`, `fpv`); the renderer draws
//! it, but the choice belongs to the scene, so the study layer can name it without wgpu.
//!
//! Contract: every scene has a default camera, and [`Camera::fits`] says which it can show.

use crate::SceneKind;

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
