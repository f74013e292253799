//! The trained networks the project ships in `assets/`, by name: the optimal pilots, the
//! LSTM goal decoders, the pretrained copilots and the diffusion copilots.
//!
//! Contract: [`Shipped::bytes`] is the file as shipped. Native builds compile the files in.
//! The page does not: its wasm holds code only (the networks are about a quarter of its
//! gzipped size and most of them go unused in any one page), so before it builds anything it
//! fetches the files its scene, preset, pilot and decoder need (`game::networks_needed`)
//! and hands each to `provide`. Asking for one it did not provide is a defect of the page, and
//! panics naming the file.

use sa_sim::{Preset, SceneKind};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shipped {
    LanderOptimal,
    LanderOptimalAuthors,
    QuadrotorOptimal,
    LanderDecoder,
    LanderDecoderAuthors,
    QuadrotorDecoder,
    LanderCopilot,
    QuadrotorCopilot,
    LanderDiffusion,
    LanderDiffusionAuthors,
    QuadrotorDiffusion,
}

impl Shipped {
    pub const ALL: [Shipped; 11] = [
        Shipped::LanderOptimal,
        Shipped::LanderOptimalAuthors,
        Shipped::QuadrotorOptimal,
        Shipped::LanderDecoder,
        Shipped::LanderDecoderAuthors,
        Shipped::QuadrotorDecoder,
        Shipped::LanderCopilot,
        Shipped::QuadrotorCopilot,
        Shipped::LanderDiffusion,
        Shipped::LanderDiffusionAuthors,
        Shipped::QuadrotorDiffusion,
    ];

    /// The optimal pilot of a scene under a preset: the authors' lander pilot was trained
    /// under their engines and rules; the quadrotor is the same scene under both.
    pub fn optimal_pilot(scene: SceneKind, preset: Preset) -> Shipped {
        match (scene, preset) {
            (SceneKind::Lander, Preset::Paper) => Shipped::LanderOptimal,
            (SceneKind::Lander, Preset::Authors) => Shipped::LanderOptimalAuthors,
            (SceneKind::Quadrotor, _) => Shipped::QuadrotorOptimal,
        }
    }

    /// The LSTM goal decoder trained on a scene's laggy pilot under a preset.
    pub fn goal_decoder(scene: SceneKind, preset: Preset) -> Shipped {
        match (scene, preset) {
            (SceneKind::Lander, Preset::Paper) => Shipped::LanderDecoder,
            (SceneKind::Lander, Preset::Authors) => Shipped::LanderDecoderAuthors,
            (SceneKind::Quadrotor, _) => Shipped::QuadrotorDecoder,
        }
    }

    /// The diffusion copilot of a scene under a preset, trained on that preset's optimal
    /// pilot (`sa train-diffusion`).
    pub fn diffusion(scene: SceneKind, preset: Preset) -> Shipped {
        match (scene, preset) {
            (SceneKind::Lander, Preset::Paper) => Shipped::LanderDiffusion,
            (SceneKind::Lander, Preset::Authors) => Shipped::LanderDiffusionAuthors,
            (SceneKind::Quadrotor, _) => Shipped::QuadrotorDiffusion,
        }
    }

    /// The copilot pretrained with the no-op pilot for a scene.
    pub fn copilot(scene: SceneKind) -> Shipped {
        match scene {
            SceneKind::Lander => Shipped::LanderCopilot,
            SceneKind::Quadrotor => Shipped::QuadrotorCopilot,
        }
    }

    /// The file's path under `assets/`, which is also its path under the page's root.
    pub fn path(self) -> &'static str {
        match self {
            Shipped::LanderOptimal => "pilots/lander-optimal.safetensors",
            Shipped::LanderOptimalAuthors => "pilots/lander-optimal-authors.safetensors",
            Shipped::QuadrotorOptimal => "pilots/quadrotor-optimal.safetensors",
            Shipped::LanderDecoder => "decoders/lander-laggy.safetensors",
            Shipped::LanderDecoderAuthors => "decoders/lander-laggy-authors.safetensors",
            Shipped::QuadrotorDecoder => "decoders/quadrotor-laggy.safetensors",
            Shipped::LanderCopilot => "copilots/lander-noop.safetensors",
            Shipped::QuadrotorCopilot => "copilots/quadrotor-noop.safetensors",
            Shipped::LanderDiffusion => "diffusion/lander.safetensors",
            Shipped::LanderDiffusionAuthors => "diffusion/lander-authors.safetensors",
            Shipped::QuadrotorDiffusion => "diffusion/quadrotor.safetensors",
        }
    }

    pub fn bytes(self) -> &'static [u8] {
        store::bytes(self)
    }
}

#[cfg(target_arch = "wasm32")]
pub use store::provide;

/// The assets this thread asked for since the last call (tests, and with the `track-assets` feature the tests of the crates above).
#[cfg(all(any(test, feature = "track-assets"), not(target_arch = "wasm32")))]
pub fn take_asked() -> Vec<Shipped> {
    store::ASKED.with(|a| std::mem::take(&mut *a.borrow_mut()))
}

#[cfg(not(target_arch = "wasm32"))]
mod store {
    use super::Shipped;

    #[cfg(any(test, feature = "track-assets"))]
    thread_local! {
        /// What this thread has asked for, so a test can check a page's fetch list.
        pub static ASKED: std::cell::RefCell<Vec<Shipped>> = const { std::cell::RefCell::new(Vec::new()) };
    }

    pub fn bytes(asset: Shipped) -> &'static [u8] {
        #[cfg(any(test, feature = "track-assets"))]
        ASKED.with(|a| a.borrow_mut().push(asset));
        match asset {
            Shipped::LanderOptimal => {
                include_bytes!("../../../assets/pilots/lander-optimal.safetensors")
            }
            Shipped::LanderOptimalAuthors => {
                include_bytes!("../../../assets/pilots/lander-optimal-authors.safetensors")
            }
            Shipped::QuadrotorOptimal => {
                include_bytes!("../../../assets/pilots/quadrotor-optimal.safetensors")
            }
            Shipped::LanderDecoder => {
                include_bytes!("../../../assets/decoders/lander-laggy.safetensors")
            }
            Shipped::LanderDecoderAuthors => {
                include_bytes!("../../../assets/decoders/lander-laggy-authors.safetensors")
            }
            Shipped::QuadrotorDecoder => {
                include_bytes!("../../../assets/decoders/quadrotor-laggy.safetensors")
            }
            Shipped::LanderCopilot => {
                include_bytes!("../../../assets/copilots/lander-noop.safetensors")
            }
            Shipped::QuadrotorCopilot => {
                include_bytes!("../../../assets/copilots/quadrotor-noop.safetensors")
            }
            Shipped::LanderDiffusion => {
                include_bytes!("../../../assets/diffusion/lander.safetensors")
            }
            Shipped::LanderDiffusionAuthors => {
                include_bytes!("../../../assets/diffusion/lander-authors.safetensors")
            }
            Shipped::QuadrotorDiffusion => {
                include_bytes!("../../../assets/diffusion/quadrotor.safetensors")
            }
        }
    }
}

#[cfg(target_arch = "wasm32")]
mod store {
    use super::Shipped;
    use std::sync::OnceLock;

    static FILES: [OnceLock<&'static [u8]>; Shipped::ALL.len()] =
        [const { OnceLock::new() }; Shipped::ALL.len()];

    /// Hands over a fetched file. The first copy given stays: the files never change while a
    /// page runs, and the leaked buffer lives as long as the page.
    pub fn provide(asset: Shipped, bytes: Vec<u8>) {
        let _ = FILES[asset as usize].set(Vec::leak(bytes));
    }

    pub fn bytes(asset: Shipped) -> &'static [u8] {
        FILES[asset as usize].get().copied().unwrap_or_else(|| {
            panic!(
                "{} was asked for before the page fetched it (a defect of the page)",
                asset.path()
            )
        })
    }
}

#[cfg(all(test, not(target_arch = "wasm32")))]
mod tests {
    use super::*;

    #[test]
    fn every_asset_is_the_file_its_path_names() {
        for a in Shipped::ALL {
            let on_disk = std::fs::read(format!(
                "{}/../../assets/{}",
                env!("CARGO_MANIFEST_DIR"),
                a.path()
            ))
            .unwrap_or_else(|e| panic!("{}: {e}", a.path()));
            assert!(on_disk == a.bytes(), "{:?} is not {}", a, a.path());
        }
    }
}
