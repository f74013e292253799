//! The page's errors (wasm only). Each displays as the sentence the page shows (the loading
//! text, the study's banner, the message line, the console), so a participant or a
//! researcher reads what failed. The variants keep apart whose it is to fix: the page's own
//! markup, the browser, a file of the site, a link's parameters, a study's file, a copilot.

use wasm_bindgen::{JsCast, JsValue};

use sa_agent::weights::WeightsError;
use sa_episode::pilots::decoding::DecodingError;
use sa_game::GameError;
use sa_game::protocol::ReplayError;
use sa_game::settings::ParamError;
use sa_study::StudyError;

#[derive(Debug, thiserror::Error)]
pub enum PageError {
    /// `web/index.html` lacks an element the code needs (a bug of the page, not the user's).
    #[error("the page has no #{0} element")]
    NoElement(String),
    #[error("#{id} is not {kind}")]
    WrongElement { id: String, kind: &'static str },
    /// A DOM call that failed without saying why (`cannot listen to #x`).
    #[error("cannot {0}")]
    Cannot(String),
    /// A browser interface refused: what was asked, and the browser's own words.
    #[error("{what}: {detail}")]
    Browser { what: &'static str, detail: String },
    #[error("IndexedDB is not available in this browser (private mode?)")]
    NoIndexedDb,
    /// A file of the site, or the receiver's answer.
    #[error("{url} {problem}")]
    Fetch { url: String, problem: FetchProblem },
    #[error("This browser offers neither WebGPU nor WebGL2 ({0}).")]
    NoGraphics(String),
    #[error("The graphics device could not be opened: {0}")]
    NoDevice(String),
    #[error("The canvas offers no surface format.")]
    NoSurfaceFormat,
    /// The offscreen pixel check of the browser tests.
    #[error("{stage}: {detail}")]
    Readback { stage: &'static str, detail: String },
    #[error("the game's networks did not load ({0}); check the connection and reload")]
    Networks(Box<PageError>),
    #[error("the stored copilot is not base64")]
    StoredNotBase64,
    #[error("The stored session {sid} is damaged ({part}: {detail}).")]
    Damaged {
        sid: String,
        part: String,
        detail: String,
    },
    #[error(transparent)]
    Settings(#[from] ParamError),
    #[error(transparent)]
    Game(#[from] GameError),
    #[error(transparent)]
    Decoding(#[from] DecodingError),
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error(transparent)]
    Study(#[from] StudyError),
    #[error(transparent)]
    Replay(#[from] ReplayError),
    #[error("scene: {0}")]
    Scene(#[from] sa_sim::UnknownScene),
    #[error(transparent)]
    Actions(#[from] sa_sim::hash::NotAnAction),
}

/// What went wrong with a fetched URL (the sentence follows the URL).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FetchProblem {
    #[error("could not be fetched")]
    Unreachable,
    #[error("did not answer within 5 s")]
    Timeout,
    #[error("answered {0}")]
    Status(u16),
    /// The receiver's refusal, with the start of its body.
    #[error("answered {status}: {body}")]
    Refused { status: u16, body: String },
    #[error("sent no body")]
    NoBody,
    #[error("sent a body that could not be read")]
    Unreadable,
    #[error("answered without a number")]
    NoNumber,
}

impl PageError {
    /// A browser interface's refusal, with its message when it gave one.
    pub fn browser(what: &'static str, e: JsValue) -> PageError {
        let detail = e
            .dyn_ref::<js_sys::Error>()
            .map(|e| String::from(e.message()))
            .or_else(|| e.as_string())
            .unwrap_or_else(|| format!("{e:?}"));
        PageError::Browser { what, detail }
    }

    pub fn fetch(url: &str, problem: FetchProblem) -> PageError {
        PageError::Fetch {
            url: url.to_string(),
            problem,
        }
    }

    pub fn cannot(what: impl Into<String>) -> PageError {
        PageError::Cannot(what.into())
    }
}
