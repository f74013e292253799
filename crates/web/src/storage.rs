//! The copilot kept across reloads, in localStorage (base64 of the safetensors body; the
//! JSON record is embedded in it).
//!
//! Contract: `save_copilot` never throws (a full or disabled storage shows a message);
//! `load_copilot` returns `Ok(None)` when nothing is stored and an error for a stored value
//! that does not load, which the caller reports before falling back to the shipped copilot.

use super::error::PageError;
use sa_agent::copilot::Copilot;
use sa_agent::weights;
use sa_episode::pilots::decoding::DecoderKind;
use sa_game::load_copilot as load_body;
use sa_sim::SceneKind;

/// One copilot per scene and decoder (a decoded copilot's network reads another input).
/// One saved copilot per scene, decoder and kind (a recurrent copilot has its own).
fn key(scene: SceneKind, decoder: DecoderKind, recurrent: bool) -> String {
    let kind = if recurrent { ".recurrent" } else { "" };
    match decoder {
        DecoderKind::Raw => format!("shared-autonomy.copilot.{}{kind}", scene.name()),
        d => format!("shared-autonomy.copilot.{}.{d}{kind}", scene.name()),
    }
}

fn storage() -> Option<web_sys::Storage> {
    web_sys::window()?.local_storage().ok()?
}

/// Keeps `copilot` in this browser; `alpha` is the one it trained at, recorded in the file.
pub fn save_copilot(scene: SceneKind, decoder: DecoderKind, copilot: &Copilot, alpha: f32) {
    let recurrent = copilot.is_recurrent();
    let (body, _) = weights::save(copilot, scene.name(), 0, alpha);
    let ok = storage().is_some_and(|s| {
        s.set_item(
            &key(scene, decoder, recurrent),
            &sa_study::base64::encode(&body),
        )
        .is_ok()
    });
    if !ok {
        super::dom::error(
            "The copilot could not be saved in this browser (storage full or disabled); export it to keep it.",
        );
    }
}

/// The stored copilot as saved: the caller attaches a decoder.
pub fn load_copilot(
    scene: SceneKind,
    decoder: DecoderKind,
    recurrent: bool,
) -> Result<Option<Copilot>, PageError> {
    let Some(text) =
        storage().and_then(|s| s.get_item(&key(scene, decoder, recurrent)).ok().flatten())
    else {
        return Ok(None);
    };
    let body = sa_study::base64::decode(&text).ok_or(PageError::StoredNotBase64)?;
    Ok(Some(load_body(scene, &body, None)?))
}

pub fn forget_copilot(scene: SceneKind, decoder: DecoderKind, recurrent: bool) {
    if let Some(s) = storage() {
        let _ = s.remove_item(&key(scene, decoder, recurrent));
    }
}
