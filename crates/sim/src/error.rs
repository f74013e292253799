//! An error shared by every layer: a setting outside the range the code can run with.
//!
//! Contract: the message names the field, the range and the value given, so a researcher's
//! typo in a config or URL is found without reading code.

/// A setting outside its range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} must be {range}, got {got}")]
pub struct OutOfRange {
    pub field: String,
    /// In words or as a Rust range: `in 1..=64`, `in [0, pi]`, `finite and within 1000`.
    pub range: String,
    pub got: String,
}

impl OutOfRange {
    pub fn new(field: impl Into<String>, range: impl Into<String>, got: impl ToString) -> Self {
        OutOfRange {
            field: field.into(),
            range: range.into(),
            got: got.to_string(),
        }
    }
}
