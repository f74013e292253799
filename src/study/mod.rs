//! User studies: the study definition a researcher writes, the protocol a participant walks
//! through, the records the page keeps, and the statistics the analysis command prints.
//!
//! Contract: everything here is pure Rust shared by the page and the native CLI. A study
//! file or URL parameter that does not make sense is refused with a [`StudyError`] naming
//! the field, before anything starts; a session record that does not parse against the
//! versioned schema is refused the same way, and nothing is ever silently dropped.

pub mod analysis;
pub mod cards;
pub mod definition;
pub mod merge;
pub mod overrides;
pub mod plan;
pub mod progress;
pub mod record;
pub mod report;

pub use crate::episode::Trajectory;
pub use definition::{Condition, Counterbalance, Item, ItemKind, StudyDef, Upload};
pub use plan::{Block, Plan, Stage};
pub use record::{EpisodeLog, Session};

/// What can be wrong with a study file, a URL parameter or a stored record.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StudyError {
    #[error("the study file is not valid JSON for a study: {0}")]
    StudyJson(String),
    #[error("study field '{field}': {message}")]
    Field {
        field: &'static str,
        message: String,
    },
    #[error("URL parameter '{name}': {message}")]
    Param { name: String, message: String },
    #[error("the session record is not readable: {0}")]
    Record(String),
    #[error("the session record has schema version {found}; this build reads version {expected}")]
    SchemaVersion { found: u32, expected: u32 },
}

pub(crate) fn field(field: &'static str, message: impl Into<String>) -> StudyError {
    StudyError::Field {
        field,
        message: message.into(),
    }
}

/// The pairs of a URL query string (`?a=1&b=x+y`), percent-decoded, in order.
pub fn query_pairs(q: &str) -> Vec<(String, String)> {
    q.trim_start_matches('?')
        .split('&')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (k, v) = p.split_once('=').unwrap_or((p, ""));
            (percent_decode(k), percent_decode(v))
        })
        .collect()
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'+' => out.push(b' '),
            b'%' if i + 2 < b.len() => {
                match std::str::from_utf8(&b[i + 1..i + 3])
                    .ok()
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
                {
                    Some(v) => {
                        out.push(v);
                        i += 2;
                    }
                    None => out.push(b'%'),
                }
            }
            c => out.push(c),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn query_strings_decode() {
        let q = query_pairs("?episodes=2&consent=Hello+there%21&x");
        assert_eq!(q[0], ("episodes".into(), "2".into()));
        assert_eq!(q[1].1, "Hello there!");
        assert_eq!(q[2], ("x".into(), String::new()));
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("%E2%9C%94"), "\u{2714}");
    }
}
