//! The copilot kept across reloads, in localStorage (base64 of the safetensors body; the
//! JSON record is embedded in it).
//!
//! Contract: `save_copilot` never throws (a full or disabled storage shows a message);
//! `load_copilot` returns `Ok(None)` when nothing is stored and an error for a stored value
//! that does not load, which the caller reports before falling back to the shipped copilot.

use crate::agent::copilot::Copilot;
use crate::agent::weights;
use crate::game::load_copilot as load_body;
use crate::sim::SceneKind;

fn key(scene: SceneKind) -> String {
    format!("shared-autonomy.copilot.{}", scene.name())
}

fn storage() -> Option<web_sys::Storage> {
    web_sys::window()?.local_storage().ok()?
}

pub fn save_copilot(scene: SceneKind, copilot: &Copilot) {
    let (body, _) = weights::save(copilot, scene.name(), 0);
    let ok = storage().is_some_and(|s| s.set_item(&key(scene), &encode(&body)).is_ok());
    if !ok {
        super::dom::error(
            "The copilot could not be saved in this browser (storage full or disabled); export it to keep it.",
        );
    }
}

pub fn load_copilot(scene: SceneKind) -> Result<Option<Copilot>, String> {
    let Some(text) = storage().and_then(|s| s.get_item(&key(scene)).ok().flatten()) else {
        return Ok(None);
    };
    let body = decode(&text).ok_or("stored copilot is not base64")?;
    load_body(scene, &body, None)
        .map(Some)
        .map_err(|e| e.to_string())
}

pub fn forget_copilot(scene: SceneKind) {
    if let Some(s) = storage() {
        let _ = s.remove_item(&key(scene));
    }
}

const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

fn encode(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

fn decode(text: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(text.len() / 4 * 3);
    let bytes = text.as_bytes();
    if !bytes.len().is_multiple_of(4) {
        return None;
    }
    for chunk in bytes.chunks(4) {
        let mut n = 0u32;
        let mut pad = 0;
        for &c in chunk {
            let v = match c {
                b'=' => {
                    pad += 1;
                    0
                }
                _ => ALPHABET.iter().position(|&a| a == c)? as u32,
            };
            n = (n << 6) | v;
        }
        let b = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&b[..3 - pad.min(2)]);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips() {
        for n in 0..10 {
            let v: Vec<u8> = (0..n).map(|i| (i * 37 + 5) as u8).collect();
            assert_eq!(decode(&encode(&v)).unwrap(), v);
        }
        assert_eq!(encode(b"Man"), "TWFu");
        assert_eq!(encode(b"Ma"), "TWE=");
        assert!(decode("abc").is_none());
    }
}
