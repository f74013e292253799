//! Standard base64 (RFC 4648, with padding), for binary data kept in text: weights and the
//! copilot's learner in browser storage and in study records. The `base64` crate does the
//! work; this module fixes the one engine every caller uses.
//!
//! Contract: `decode(encode(b)) == b`; text that is not canonical padded base64 (a stray
//! `=`, padding in the middle, non-zero trailing bits, a wrong length) decodes to `None`.

use base64::Engine;
use base64::engine::general_purpose::STANDARD;

pub fn encode(bytes: &[u8]) -> String {
    STANDARD.encode(bytes)
}

pub fn decode(text: &str) -> Option<Vec<u8>> {
    STANDARD.decode(text).ok()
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

    /// The hand-written decoder took "A=AA" for two zero bytes and "====" for one.
    #[test]
    fn misplaced_padding_is_refused() {
        for bad in ["A=AA", "====", "TW=u", "TWE", "TWF=", "TWE=TWE="] {
            assert!(decode(bad).is_none(), "{bad}");
        }
    }
}
