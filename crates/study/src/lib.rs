//! User studies: the study definition a researcher writes, the protocol a participant walks
//! through, the records the page keeps, and the statistics the analysis command prints.
//!
//! Contract: everything here is pure Rust shared by the page and the native CLI. A study
//! file or URL parameter that does not make sense is refused with a [`StudyError`] naming
//! the field, before anything starts; a session record that does not parse against the
//! versioned schema is refused the same way, and nothing is ever silently dropped.

pub mod analysis;
pub mod approvals;
pub mod base64;
pub mod cards;
pub mod condition;
pub mod definition;
pub mod design;
pub mod design_report;
pub mod fields;
pub mod figure3;
/// Test sessions, for this crate's tests and (feature `fixtures`) the crates above it.
#[cfg(all(not(target_arch = "wasm32"), any(test, feature = "fixtures")))]
pub mod fixtures;
pub mod json;
pub mod jspsych;
pub mod log;
pub mod markdown;
pub mod merge;
pub mod overrides;
pub mod pace;
pub mod plan;
pub mod power;
pub mod problem;
pub mod progress;
pub mod rates;
pub mod record;
pub mod report;
pub mod screen;
pub mod scripts;
pub mod sessions;
pub mod startup;
pub mod tables;
pub mod verify;

pub use definition::{Condition, Counterbalance, Item, ItemKind, StudyDef, Upload};
pub use plan::{Block, Plan, Stage};
pub use record::{EpisodeLog, Session};
pub use sa_episode::episode::Trajectory;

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
    #[error(
        "the session record has schema version {found}; this build reads versions 1 to {expected}"
    )]
    SchemaVersion { found: u32, expected: u32 },
    #[error("the session has not earned its completion code: {0}")]
    NotEarned(String),
}

pub(crate) fn field(field: &'static str, message: impl Into<String>) -> StudyError {
    StudyError::Field {
        field,
        message: message.into(),
    }
}

/// The known name nearest to `name` (case folded, by edit distance), when it is near
/// enough to be what was meant.
pub fn nearest<'a>(name: &str, known: &[&'a str]) -> Option<&'a str> {
    let folded = name.to_ascii_lowercase();
    known
        .iter()
        .map(|k| {
            (
                strsim::damerau_levenshtein(&folded, &k.to_ascii_lowercase()),
                *k,
            )
        })
        .filter(|(d, k)| *d <= 2.max(k.len() / 3))
        .min()
        .map(|(_, k)| k)
}

/// The pairs of a URL query string (`?a=1&b=x+y`), percent-decoded, in order; bytes that
/// are not UTF-8 become U+FFFD (what a page shows; the receiver uses [`query_pairs_strict`]).
pub fn query_pairs(q: &str) -> Vec<(String, String)> {
    form_urlencoded::parse(q.trim_start_matches('?').as_bytes())
        .map(|(k, v)| (k.into_owned(), v.into_owned()))
        .collect()
}

/// [`query_pairs`], refusing a parameter whose decoded bytes are not UTF-8 (so that `%FF`
/// and `%FE` can never name one participant). Split here and decoded by `percent-encoding`:
/// `form_urlencoded` decodes lossily only, which is what this refuses.
pub fn query_pairs_strict(q: &str) -> Result<Vec<(String, String)>, StudyError> {
    pairs(q)
        .map(|(k, v)| {
            let strict = |s: &str| {
                let plus = s.replace('+', " ");
                percent_encoding::percent_decode_str(&plus)
                    .decode_utf8()
                    .map(|c| c.into_owned())
                    .map_err(|_| StudyError::Param {
                        name: decode(k).chars().take(40).collect(),
                        message: "its percent-decoded bytes are not UTF-8 text".into(),
                    })
            };
            Ok((strict(k)?, strict(v)?))
        })
        .collect()
}

fn pairs(q: &str) -> impl Iterator<Item = (&str, &str)> {
    q.trim_start_matches('?')
        .split('&')
        .filter(|p| !p.is_empty())
        .map(|p| p.split_once('=').unwrap_or((p, "")))
}

/// A name in an error message, readable whatever its bytes.
fn decode(s: &str) -> String {
    let plus = s.replace('+', " ");
    percent_encoding::percent_decode_str(&plus)
        .decode_utf8_lossy()
        .into_owned()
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
        assert_eq!(query_pairs("a=100%")[0].1, "100%");
        assert_eq!(query_pairs("a=%E2%9C%94")[0].1, "\u{2714}");
    }

    /// `%FF%FE` and `%FE%FF` once decoded to one participant (both U+FFFD twice).
    #[test]
    fn bytes_that_are_not_utf8_are_refused_by_the_strict_decoder() {
        assert!(query_pairs_strict("participant=%FF%FE").is_err());
        assert_eq!(query_pairs_strict("participant=P%207").unwrap()[0].1, "P 7");
    }
}
