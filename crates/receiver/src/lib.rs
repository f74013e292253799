//! The study receiver behind `sa receive`: participants' pages POST whole sessions to
//! `/upload` and pieces of them (each finished episode, questionnaire and copilot snapshot)
//! to `/piece`, and ask `/assign` for their counterbalancing number.
//!
//! Contract, against a stranger on the open internet as much as a participant:
//! - A session belongs to the browser that started it: its pieces carry the session's
//!   token ([`sa_study::Session::token`]), and a piece with another token is another
//!   session ([`sessions`]).
//! - Only the studies the receiver was given (`--study FILE`) are stored, unless it runs
//!   open (then at most `max_studies` ids); a session must have run its study's plan (up to
//!   what its links may change), so episodes are capped by the real plan. Records with
//!   unknown fields are refused. Disk is reserved per study and in all before any write.
//! - A completion code is answered only to a session that earned it: the study as served,
//!   every planned episode and questionnaire, each episode's seed the plan's and its replay
//!   exact ([`sa_study::verify::earned`], the analysis's own check), and its pieces came no
//!   faster than their play, by the receiver's own clock ([`sa_study::log::paced`], at
//!   `--pace`); a whole session uploaded without its pieces is never answered a code.
//! - `/assign` answers the participant's own number, drawn from shuffled blocks
//!   ([`assign`]); `/assign` and `/piece` are rate-limited per client address.
//! - Every failure is answered with a status; a slow or hostile client costs a descriptor
//!   and the bytes it sent, never a worker ([`http`]); a worker that panics is replaced and
//!   its budget given back ([`serve`]); logging never panics ([`log`]).

pub mod assign;
pub mod files;
pub mod http;
pub mod limits;
pub mod log;
pub mod serve;
pub mod sessions;

use ::http::StatusCode;
use std::collections::HashMap;
use std::net::IpAddr;
use std::path::PathBuf;
use std::time::Instant;

use sa_sim::hash::Fnv1a;
use sa_study::definition::StudyDef;
use sa_study::log::{Arrival, paced};
use sa_study::record::{is_token, parse_export};
use sa_study::startup::check_participant_id;
use sa_study::verify::{episodes_check_out, ran_served};
use sa_study::{Session, query_pairs_strict};

use http::json_err;
use log::note;

/// Why a request was not served; each maps to one status.
#[derive(Debug, thiserror::Error)]
pub enum ReceiverError {
    /// The request is malformed or asks what the receiver does not do: 400.
    #[error("{0}")]
    Refused(String),
    /// The study is not one this receiver serves, or past its cap: 403.
    #[error("{0}")]
    Forbidden(String),
    /// It does not fit what is stored (another header, a changed item): 409.
    #[error("{0}")]
    Conflict(String),
    /// A quota is used up: 507.
    #[error("{0}")]
    Full(String),
    /// Too many requests from this client: 429.
    #[error("{0}")]
    TooMany(String),
    /// The disk or the system failed: 500. The detail (which may name the server's paths)
    /// goes to the log; the client is told only that it was not stored.
    #[error("storage: {0}")]
    Io(std::io::Error),
}

/// A full disk (or quota) is 507, as a used-up quota is: the client's page keeps the piece
/// and sends it again later. Any other failure is 500.
impl From<std::io::Error> for ReceiverError {
    fn from(e: std::io::Error) -> ReceiverError {
        use std::io::ErrorKind;
        match e.kind() {
            ErrorKind::StorageFull | ErrorKind::QuotaExceeded => {
                note!("the disk is full: {e}");
                ReceiverError::Full(
                    "the receiver's disk is full; nothing of this request was stored, try again later"
                        .into(),
                )
            }
            _ => ReceiverError::Io(e),
        }
    }
}

impl ReceiverError {
    fn status(&self) -> StatusCode {
        match self {
            ReceiverError::Refused(_) => StatusCode::BAD_REQUEST,
            ReceiverError::Forbidden(_) => StatusCode::FORBIDDEN,
            ReceiverError::Conflict(_) => StatusCode::CONFLICT,
            ReceiverError::Full(_) => StatusCode::INSUFFICIENT_STORAGE,
            ReceiverError::TooMany(_) => StatusCode::TOO_MANY_REQUESTS,
            ReceiverError::Io(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }
}

/// Everything a receiver is told at start.
pub struct Config {
    pub dir: PathBuf,
    /// The studies served, by id (the files as the receiver holds them, codes withheld).
    pub studies: Vec<StudyDef>,
    /// Store sessions of any study id (at most `max_studies`), for trying a study out.
    pub open: bool,
    pub max_studies: usize,
    /// (study, code): the code answered to a session of that study that earned it.
    pub codes: Vec<(String, String)>,
    pub max_study_bytes: u64,
    pub max_total_bytes: u64,
    /// Sessions in one `/upload` (a researcher's "export all" holds several).
    pub max_sessions_per_upload: usize,
    /// Token buckets per client address: (burst, per second).
    pub assign_rate: (f64, f64),
    pub upload_rate: (f64, f64),
    pub piece_rate: (f64, f64),
    /// The least share of real time a session's play may have taken to earn its code
    /// ([`sa_study::log::paced`]); 0 turns the check off.
    pub pace: f64,
    /// The sites (`https://lab.example.org`) whose pages may use the receiver; empty: no
    /// page of any site (tools that send no `Origin` still may).
    pub allow_origins: Vec<String>,
}

/// The receiver's state; [`Receiver::handle`] answers one whole request.
pub struct Receiver {
    dir: PathBuf,
    studies: HashMap<String, StudyDef>,
    open: bool,
    max_studies: usize,
    codes: HashMap<String, String>,
    max_sessions_per_upload: usize,
    usage: limits::Usage,
    assign_limit: limits::RateLimit,
    piece_limit: limits::RateLimit,
    upload_limit: limits::RateLimit,
    assignments: assign::Assignments,
    sessions: sessions::Sessions,
    pace: f64,
    allow_origins: Vec<String>,
}

/// A whole request, as the front end read it.
pub struct Request {
    pub method: String,
    /// Path and query, as sent.
    pub target: String,
    pub body: Vec<u8>,
    pub client: IpAddr,
    /// The `Origin` header, when a browser sent one.
    pub origin: Option<String>,
}

impl Request {
    pub fn path(&self) -> &str {
        self.target.split('?').next().unwrap_or("")
    }

    pub fn query(&self) -> &str {
        self.target.split_once('?').map_or("", |(_, q)| q)
    }
}

/// A stored file's name, as answered to a client.
fn file_name(p: &std::path::Path) -> String {
    p.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}

/// The number of distinct condition orders a study's counterbalancing cycles through (the
/// size of the receiver's shuffled blocks); 12 for a study it does not hold.
pub fn order_period(def: Option<&StudyDef>) -> u64 {
    let Some(def) = def else { return 12 };
    let order = |n| sa_study::plan::order(def, n);
    (1..=48u64)
        .find(|&p| (0..96).all(|n| order(n) == order(n % p)))
        .unwrap_or(12)
}

impl Receiver {
    pub fn new(c: Config) -> Result<Receiver, ReceiverError> {
        std::fs::create_dir_all(&c.dir)?;
        let mut studies = HashMap::new();
        for s in c.studies {
            studies.insert(s.id.clone(), s);
        }
        for (study, _) in &c.codes {
            let Some(def) = studies.get(study) else {
                return Err(ReceiverError::Refused(format!(
                    "a completion code for '{study}' needs its study file (--study), so that \
                     sessions can be checked against the real plan"
                )));
            };
            // Accepted silently before, and never answered: the page shows its own code.
            if !def.completion_code_from_receiver {
                return Err(ReceiverError::Refused(format!(
                    "a completion code for '{study}', whose study file does not withhold its \
                     code (completion_code_from_receiver is false): its pages show their own \
                     and never ask the receiver"
                )));
            }
        }
        if studies.is_empty() && !c.open {
            return Err(ReceiverError::Refused(
                "name the studies this receiver serves with --study FILE (or run it --open, \
                 for trying a study out)"
                    .into(),
            ));
        }
        let assignments = assign::Assignments::new()?;
        assignments.repair_all(&c.dir)?;
        Ok(Receiver {
            usage: limits::Usage::measure(&c.dir, c.max_study_bytes, c.max_total_bytes),
            dir: c.dir,
            studies,
            open: c.open,
            max_studies: c.max_studies,
            codes: c.codes.into_iter().collect(),
            max_sessions_per_upload: c.max_sessions_per_upload,
            assign_limit: limits::RateLimit::new(c.assign_rate.0, c.assign_rate.1),
            piece_limit: limits::RateLimit::new(c.piece_rate.0, c.piece_rate.1),
            upload_limit: limits::RateLimit::new(c.upload_rate.0, c.upload_rate.1),
            assignments,
            sessions: sessions::Sessions::default(),
            pace: c.pace,
            allow_origins: c.allow_origins,
        })
    }

    /// The `Access-Control-Allow-Origin` of the answer to `r`: the request's own site if it
    /// is one the receiver names, else none.
    pub fn allow_origin(&self, r: &Request) -> Option<String> {
        r.origin
            .as_ref()
            .filter(|o| self.allow_origins.contains(o))
            .cloned()
    }

    /// Answers one request: a status line and a JSON body.
    pub fn handle(&self, r: &Request) -> (StatusCode, String) {
        // Another site's page (its visitors' browsers, each a new address past the
        // per-address limits) cannot use a receiver that names its study's site.
        if let Some(o) = &r.origin
            && !self.allow_origins.contains(o)
        {
            return (
                StatusCode::FORBIDDEN,
                json_err(
                    "this receiver takes requests from its study's own site only (sa receive --allow-origin)",
                ),
            );
        }
        let result = match http::Endpoint::of(&r.method, r.path()) {
            Some(http::Endpoint::Preflight) => return (StatusCode::NO_CONTENT, String::new()),
            Some(http::Endpoint::Health) => {
                return (
                    StatusCode::OK,
                    serde_json::json!({ "ok": true, "log_lines_dropped": log::dropped() })
                        .to_string(),
                );
            }
            Some(http::Endpoint::Assign) => self.assign(r),
            Some(http::Endpoint::Upload) => self.upload(r),
            Some(http::Endpoint::Piece) => self.piece(r),
            None => {
                return (
                    StatusCode::NOT_FOUND,
                    json_err("POST a session to /upload (or a piece to /piece)"),
                );
            }
        };
        match result {
            Ok(v) => (StatusCode::OK, v.to_string()),
            Err(e) => {
                let said = match &e {
                    ReceiverError::Io(_) => {
                        note!("{} {}: {e}", r.method, r.path());
                        "the receiver could not store this; nothing of it was kept, try again later"
                            .to_string()
                    }
                    e => e.to_string(),
                };
                (e.status(), json_err(&said))
            }
        }
    }

    /// Whether sessions of `study` may be stored, and the served definition if there is one.
    fn study(&self, study: &str) -> Result<Option<&StudyDef>, ReceiverError> {
        files::check_study_id(study)?;
        if let Some(def) = self.studies.get(study) {
            return Ok(Some(def));
        }
        if !self.open {
            return Err(ReceiverError::Forbidden(format!(
                "this receiver does not collect the study '{study}'"
            )));
        }
        if !self.usage.has(study) && self.usage.studies() >= self.max_studies {
            return Err(ReceiverError::Forbidden(format!(
                "this receiver holds its limit of {} studies",
                self.max_studies
            )));
        }
        Ok(None)
    }

    /// A session may be stored: its token is there, its study is served, and it ran the
    /// served study's plan (up to the fields its links may change).
    fn admit(&self, s: &Session) -> Result<(), ReceiverError> {
        // The page's rule for ids: blank, control-character and 10,000-character ids were
        // taken here (and earned the code) while `/assign` refused them.
        check_participant_id(&s.participant).map_err(|e| ReceiverError::Refused(e.to_string()))?;
        if s.preview {
            return Err(ReceiverError::Refused(
                "a preview session (preview=1) is never collected".into(),
            ));
        }
        if s.rehearsal.is_some() {
            return Err(ReceiverError::Refused(
                "a rehearsed session (a simulated participant) is never collected".into(),
            ));
        }
        match &s.token {
            Some(t) if is_token(t) => {}
            _ => {
                return Err(ReceiverError::Refused(
                    "the session has no session token; reload the study page".into(),
                ));
            }
        }
        if let Some(def) = self.study(&s.study.id)? {
            const PLAN: [&str; 8] = [
                "scene",
                "conditions",
                "counterbalance",
                "practice_condition",
                "practice_episodes",
                "episodes_per_condition",
                "max_episode_steps",
                "seed",
            ];
            let off: Vec<String> = def
                .differing_fields(&s.study)
                .into_iter()
                .filter(|f| PLAN.contains(&f.as_str()) && !def.link_may_change(f))
                .collect();
            if !off.is_empty() {
                return Err(ReceiverError::Conflict(format!(
                    "the session's plan differs from the study's in {}",
                    off.join(", ")
                )));
            }
        }
        Ok(())
    }

    /// The completion code, if the session's study has one here and the session earned it.
    /// A session earns it through its pieces only, as the receiver stored and timed them: a
    /// whole session uploaded at once could have been made in seconds by a program flying
    /// the simulator, so an upload is answered the code of the pieces its session sent.
    fn code_for(&self, s: &Session) -> Result<Option<&str>, ReceiverError> {
        let (Some(code), Some(def)) = (self.codes.get(&s.study.id), self.studies.get(&s.study.id))
        else {
            return Ok(None);
        };
        if !s.study.completion_code_from_receiver {
            return Ok(None);
        }
        let pace = self.pace;
        let refused = |whole: &Session, e: String| {
            note!("no completion code for {}: {e}", whole.session_id);
            false
        };
        let cheap = |header: &Session, arrivals: &[Arrival]| {
            let fps = header.study.scene.spec().fps;
            let checked = ran_served(header, def)
                .map_err(|e| e.to_string())
                .and_then(|()| {
                    if pace > 0.0 {
                        paced(arrivals, fps, pace).map_err(|e| e.to_string())
                    } else {
                        Ok(())
                    }
                });
            checked.map_or_else(|e| refused(header, e), |()| true)
        };
        let costly = |whole: &Session| {
            episodes_check_out(whole).map_or_else(|e| refused(whole, e.to_string()), |()| true)
        };
        let ok = self.sessions.verdict(&self.dir, s, cheap, costly)?;
        Ok(ok.then_some(code.as_str()))
    }

    fn assign(&self, r: &Request) -> Result<serde_json::Value, ReceiverError> {
        if !self.assign_limit.allow(r.client, Instant::now()) {
            return Err(ReceiverError::TooMany(
                "too many numbers asked from this address; try again in a minute".into(),
            ));
        }
        let q = query_pairs_strict(r.query()).map_err(|e| ReceiverError::Refused(e.to_string()))?;
        let get = |k: &str| q.iter().find(|(n, _)| n == k).map(|(_, v)| v.as_str());
        let (Some(study), Some(participant)) = (get("study"), get("participant")) else {
            return Err(ReceiverError::Refused(
                "GET /assign?study=ID&participant=P".into(),
            ));
        };
        let def = self.study(study)?;
        check_participant_id(participant).map_err(|e| ReceiverError::Refused(e.to_string()))?;
        self.usage.reserve(study, 0)?;
        let n = self
            .assignments
            .number(&self.dir, study, participant, order_period(def))?;
        Ok(serde_json::json!({ "ok": true, "number": n }))
    }

    fn upload(&self, r: &Request) -> Result<serde_json::Value, ReceiverError> {
        // One address once sent 200 complete uploads in 67 s (480 MB stored), and an honest
        // participant's pieces waited a median of 4.7 s behind them.
        if !self.upload_limit.allow(r.client, Instant::now()) {
            return Err(ReceiverError::TooMany(
                "too many uploads from this address; try again in a minute".into(),
            ));
        }
        let text = std::str::from_utf8(&r.body)
            .map_err(|_| ReceiverError::Refused("the body is not UTF-8 text".into()))?;
        let sessions = parse_export(text).map_err(|e| ReceiverError::Refused(e.to_string()))?;
        if sessions.len() > self.max_sessions_per_upload {
            return Err(ReceiverError::Refused(format!(
                "{} sessions in one upload; at most {}",
                sessions.len(),
                self.max_sessions_per_upload
            )));
        }
        for s in &sessions {
            self.admit(s)?;
        }
        let mut stored = Vec::new();
        let mut code = None;
        let single = sessions.len() == 1;
        for s in &sessions {
            // A lone session is kept as sent (a record refuses unknown fields, so only its
            // layout can differ); one of a list is written out again by itself.
            let owned;
            let bytes = if single {
                &r.body[..]
            } else {
                owned = serde_json::to_vec(s).expect("a session serializes");
                &owned[..]
            };
            let sub = files::study_dir(&self.dir, &s.study.id)?;
            let who: String = sa_study::record::file_safe(&s.participant)
                .chars()
                .take(64)
                .collect();
            // Named by content: the same upload again (a retry, or a copy sent many times)
            // is the file already stored, and costs nothing more.
            let base = format!("{who}-{:016x}", Fnv1a::of(bytes));
            let name = |k: u32| match k {
                0 => format!("{base}.json"),
                k => format!("{base}-{k}.json"),
            };
            if let Some(same) = (0..16)
                .map(|k| sub.join(name(k)))
                .find(|p| std::fs::read(p).is_ok_and(|b| b == bytes))
            {
                note!("{} uploaded again: already stored", s.session_id);
                stored.push(file_name(&same));
                if code.is_none() {
                    code = self.code_for(s)?;
                }
                continue;
            }
            self.usage.reserve(&s.study.id, bytes.len() as u64)?;
            let name = match files::write_new(&sub, bytes, name) {
                Ok(n) => n,
                Err(e) => {
                    self.usage.release(&s.study.id, bytes.len() as u64);
                    return Err(e);
                }
            };
            note!(
                "stored {} ({} episodes) as {}",
                s.session_id,
                s.episodes.len(),
                name.display()
            );
            // The file's name only: the client never learns the server's paths.
            stored.push(file_name(&name));
            if code.is_none() {
                code = self.code_for(s)?;
            }
        }
        let mut answer = serde_json::json!({ "ok": true, "stored": stored });
        if let Some(c) = code {
            answer["completion_code"] = c.into();
        }
        Ok(answer)
    }

    fn piece(&self, r: &Request) -> Result<serde_json::Value, ReceiverError> {
        if !self.piece_limit.allow(r.client, Instant::now()) {
            return Err(ReceiverError::TooMany(
                "too many pieces from this address; the page tries again".into(),
            ));
        }
        let text = std::str::from_utf8(&r.body)
            .map_err(|_| ReceiverError::Refused("the body is not UTF-8 text".into()))?;
        let piece = Session::parse(text).map_err(|e| ReceiverError::Refused(e.to_string()))?;
        self.admit(&piece)?;
        let stored = match self.sessions.store(&self.dir, piece.clone(), &self.usage) {
            Ok(s) => s,
            Err(e) => {
                if matches!(e, ReceiverError::Conflict(_)) {
                    note!("refused a piece of {}: {e}", piece.session_id);
                }
                return Err(e);
            }
        };
        if stored.added > 0 {
            note!(
                "merged into {}: {} items added ({} episodes in all)",
                piece.session_id,
                stored.added,
                stored.episodes
            );
        }
        let mut answer = serde_json::json!({
            "ok": true,
            "episodes": stored.episodes,
            "answers": stored.answers,
            "copilots": stored.copilots,
            "already_stored": stored.already_stored,
            "complete": stored.complete,
        });
        if stored.complete
            && let Some(c) = self.code_for(&piece)?
        {
            answer["completion_code"] = c.into();
        }
        Ok(answer)
    }
}
