//! The study file's smaller value types: questionnaire items, input devices and where the
//! session is uploaded, with the defaults serde fills in.
//!
//! Contract: unknown fields are refused (`deny_unknown_fields`), as in the study itself.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ItemKind {
    /// A 7-point agreement scale, answered 1 (low label) to 7 (high label).
    Likert7,
    /// Free text.
    Text,
}

/// One questionnaire item.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Item {
    /// Names the answer in records and the report (unique within its questionnaire).
    pub id: String,
    /// The statement or question shown.
    pub text: String,
    /// `likert7` (a 7-point agreement scale) or `text` (free text, never required).
    pub kind: ItemKind,
    /// The label of the scale's 1.
    #[serde(default = "default_low")]
    pub low: String,
    /// The label of the scale's 7.
    #[serde(default = "default_high")]
    pub high: String,
    /// Whether the participant must answer before going on (free text never is).
    #[serde(default = "default_required")]
    pub required: bool,
}

pub(super) fn default_low() -> String {
    "Strongly disagree".into()
}
pub(super) fn default_high() -> String {
    "Strongly agree".into()
}
fn default_required() -> bool {
    true
}

/// An input device a participant may fly with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Device {
    Keyboard,
    Gamepad,
    /// The on-screen buttons of a touch screen.
    Touch,
}

impl Device {
    pub const ALL: [Device; 3] = [Device::Keyboard, Device::Gamepad, Device::Touch];

    pub fn name(self) -> &'static str {
        match self {
            Device::Keyboard => "keyboard",
            Device::Gamepad => "gamepad",
            Device::Touch => "touch",
        }
    }
}

/// Where the finished session is sent. Nothing is sent anywhere unless a study names this.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Upload {
    /// An http(s) URL that accepts a POST of the session JSON (`sa receive` is one).
    pub url: String,
    /// Tries before the participant is offered the download instead (backoff 1 s, 2 s, 4 s...).
    #[serde(default = "default_attempts")]
    pub attempts: u32,
    /// Send each finished episode, questionnaire and copilot snapshot as it is made, to the
    /// receiver's `/piece` beside `url` (which must then end in `/upload`), so a participant
    /// who drops out leaves everything they finished with the researcher. Off: one upload of
    /// the whole session at the end.
    #[serde(default = "default_pieces")]
    pub pieces: bool,
}

fn default_pieces() -> bool {
    true
}

impl Upload {
    /// Where pieces go: `url` with its last path segment `upload` replaced by `piece`.
    pub fn piece_url(&self) -> Option<String> {
        let (base, query) = match self.url.split_once('?') {
            Some((b, q)) => (b, Some(q)),
            None => (self.url.as_str(), None),
        };
        let stem = base.strip_suffix("/upload")?;
        Some(match query {
            Some(q) => format!("{stem}/piece?{q}"),
            None => format!("{stem}/piece"),
        })
    }
}

fn default_attempts() -> u32 {
    5
}
