//! User studies: the study definition a researcher writes, the protocol a participant walks
//! through, the records the page keeps, and the statistics the analysis command prints.
//!
//! Contract: everything here is pure Rust shared by the page and the native CLI. A study
//! file or URL parameter that does not make sense is refused with a [`StudyError`] naming
//! the field, before anything starts; a session record that does not parse against the
//! versioned schema is refused the same way, and nothing is ever silently dropped.

pub mod analysis;
pub mod definition;
pub mod plan;
pub mod record;
pub mod stats;

pub use definition::{Condition, Counterbalance, Item, ItemKind, StudyDef, Upload};
pub use plan::{Block, Plan, Stage};
pub use record::{EpisodeLog, Session, Trajectory};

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
