//! `sa receive`: the study's receiver. Participants' pages POST whole sessions to `/upload`
//! and pieces of them (each finished episode, questionnaire and copilot snapshot) to
//! `/piece`, and ask `/assign` for their counterbalancing number.
//!
//! Contract: a session or piece is stored only after it parses and passes the record's
//! checks, and is written and synced (file and folder) before the 200 (see `storage`);
//! every failure is answered with a status; a slow or hostile client costs a descriptor and
//! its bytes, never a worker or a crash (see `http`); the same participant always gets the
//! same number back, and numbers are handed out in turn so that orders fill evenly.

mod http;
mod storage;

use std::io::{Read, Write};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result, bail};

use shared_autonomy::study::definition::is_study_id;
use shared_autonomy::study::record::parse_export;
use shared_autonomy::study::{Plan, Session, Stage, query_pairs};

use http::{InUse, Job, Request, Route, json_err, response};
use storage::{Assignments, PieceError};

#[derive(clap::Args)]
pub struct ReceiveArgs {
    /// Where uploads are stored: `DIR/STUDY/` holds whole uploads (one file each),
    /// `DIR/STUDY/sessions/` the sessions merged from pieces, `DIR/STUDY/assignments.tsv`
    /// the numbers handed out.
    #[arg(long, default_value = "uploads")]
    dir: PathBuf,
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// 0 picks a free port (printed).
    #[arg(long, default_value_t = 8787)]
    port: u16,
    /// Uploads larger than this many MiB are refused (a 30-minute session is a few MiB).
    #[arg(long, default_value_t = 32)]
    max_body_mib: usize,
    /// STUDY=CODE: the completion code of a study whose file withholds it
    /// (`completion_code_from_receiver`), answered to the upload or piece that completes a
    /// session of that study. Repeatable.
    #[arg(long = "completion-code", value_name = "STUDY=CODE")]
    completion_codes: Vec<String>,
}

/// Requests served at once: a fixed pool of workers, started with the receiver, so no
/// thread is ever spawned (or fails to be) under load.
const WORKERS: usize = 16;
/// Whole requests waiting for a worker; past this the receiver answers 503 at once.
const QUEUE: usize = 64;
/// The whole request (line, headers, body) must arrive within this, however it trickles.
const REQUEST_DEADLINE: Duration = Duration::from_secs(30);
/// A request line or header longer than this is refused (431), as are more headers.
const MAX_LINE: usize = 8 << 10;
const MAX_HEADERS: usize = 64;
/// Descriptors kept free for the workers' files and the process itself.
const SPARE_DESCRIPTORS: usize = 64 + 4 * WORKERS;

struct Receiver {
    dir: PathBuf,
    codes: Vec<(String, String)>,
    merging: Mutex<()>,
    assignments: Assignments,
}

pub fn receive(args: ReceiveArgs) -> Result<()> {
    let mut codes = Vec::new();
    for c in &args.completion_codes {
        let Some((study, code)) = c.split_once('=') else {
            bail!("--completion-code takes STUDY=CODE, got '{c}'");
        };
        if !is_study_id(study) || code.is_empty() {
            bail!("--completion-code '{c}': the study must be a study id and the code non-empty");
        }
        codes.push((study.to_string(), code.to_string()));
    }
    std::fs::create_dir_all(&args.dir)
        .with_context(|| format!("creating {}", args.dir.display()))?;
    let swept = storage::sweep_temporary(&args.dir);
    if swept > 0 {
        eprintln!("removed {swept} unfinished writes left by an earlier receiver");
    }
    let listener = std::net::TcpListener::bind((args.host.as_str(), args.port))
        .with_context(|| format!("listening on {}:{}", args.host, args.port))?;
    let addr = listener.local_addr()?;
    println!(
        "receiving study uploads at http://{addr}/upload (pieces at /piece, numbers at /assign), storing them in {}",
        args.dir.display()
    );
    std::io::stdout().flush()?;
    let max_body = args.max_body_mib << 20;
    let max_in_flight = WORKERS + QUEUE;
    let limits = http::Limits {
        max_body,
        max_line: MAX_LINE,
        max_headers: MAX_HEADERS,
        deadline: REQUEST_DEADLINE,
        max_connections: open_file_limit()
            .saturating_sub(SPARE_DESCRIPTORS)
            .clamp(16, 8192),
        // Room for a few of the largest bodies at once, and many small ones.
        buffer_budget: (4 * max_body).max(256 << 20),
        max_in_flight,
    };
    let receiver = Arc::new(Receiver {
        dir: args.dir.clone(),
        codes,
        merging: Mutex::new(()),
        assignments: Assignments::default(),
    });
    let in_use = Arc::new(InUse::default());
    let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(max_in_flight);
    let rx = Arc::new(Mutex::new(rx));
    for i in 0..WORKERS {
        let (rx, receiver, in_use) = (rx.clone(), receiver.clone(), in_use.clone());
        std::thread::Builder::new()
            .name(format!("upload-{i}"))
            .spawn(move || {
                loop {
                    let next = rx.lock().map(|r| r.recv());
                    let Ok(Ok(job)) = next else { return };
                    let (status, body) = receiver.handle(&job.request);
                    drop(job.request);
                    in_use
                        .bytes
                        .fetch_sub(job.reserved, std::sync::atomic::Ordering::Relaxed);
                    answer(&job.stream, status, &body);
                    in_use
                        .requests
                        .fetch_sub(1, std::sync::atomic::Ordering::Relaxed);
                }
            })
            .context("starting the upload workers")?;
    }
    http::serve(listener, limits, route, tx, in_use).context("the receiver stopped")
}

/// The process's soft limit on open descriptors (Linux reports it in /proc; elsewhere the
/// common default).
fn open_file_limit() -> usize {
    std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("Max open files"))
                .and_then(|l| l.split_whitespace().nth(3).and_then(|n| n.parse().ok()))
        })
        .unwrap_or(1024)
}

fn route(method: &str, path: &str) -> Route {
    match (method, path) {
        ("OPTIONS", _) | ("GET", "/health" | "/assign") => Route::NoBody,
        ("POST", "/upload" | "/piece") => Route::Body,
        _ => Route::Unknown,
    }
}

/// Writes the answer and lingers a moment, so it is read rather than reset.
fn answer(stream: &std::net::TcpStream, status: &str, body: &str) {
    let mut s = stream;
    let _ = stream.set_write_timeout(Some(Duration::from_secs(10)));
    let _ = s.write_all(response(status, body).as_bytes());
    let _ = s.flush();
    let _ = stream.shutdown(std::net::Shutdown::Write);
    let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
    let mut sink = [0u8; 4096];
    for _ in 0..16 {
        match s.read(&mut sink) {
            Ok(0) | Err(_) => break,
            Ok(_) => {}
        }
    }
}

/// Whether a session has everything its plan asks for.
fn complete(s: &Session) -> bool {
    let plan = Plan::new(&s.study, s.participant_number);
    s.completed_at.is_some()
        && s.stage(&plan, !s.study.final_questions.is_empty()) == Stage::Complete
}

impl Receiver {
    fn code_for(&self, s: &Session) -> Option<&str> {
        if !(s.study.completion_code_from_receiver && complete(s)) {
            return None;
        }
        self.codes
            .iter()
            .find(|(study, _)| *study == s.study.id)
            .map(|(_, c)| c.as_str())
    }

    fn handle(&self, r: &Request) -> (&'static str, String) {
        match (r.method.as_str(), r.path()) {
            ("OPTIONS", _) => ("204 No Content", String::new()),
            ("GET", "/health") => ("200 OK", "{\"ok\":true}".into()),
            ("GET", "/assign") => self.assign(r),
            ("POST", "/upload") => self.upload(r),
            ("POST", "/piece") => self.piece(r),
            _ => ("404 Not Found", json_err("POST a session to /upload")),
        }
    }

    fn assign(&self, r: &Request) -> (&'static str, String) {
        let q = query_pairs(r.query());
        let get = |k: &str| q.iter().find(|(n, _)| n == k).map(|(_, v)| v.as_str());
        let (Some(study), Some(participant)) = (get("study"), get("participant")) else {
            return (
                "400 Bad Request",
                json_err("GET /assign?study=ID&participant=P"),
            );
        };
        if !is_study_id(study) {
            return ("400 Bad Request", json_err("'study' is not a study id"));
        }
        if participant.is_empty()
            || participant.len() > 128
            || participant.chars().any(char::is_control)
        {
            return (
                "400 Bad Request",
                json_err(
                    "'participant' must be 1 to 128 characters, none of them control characters",
                ),
            );
        }
        match self.assignments.number(&self.dir, study, participant) {
            Ok((number, new)) => {
                eprintln!(
                    "{} number {number} for {participant} in {study}",
                    if new { "assigned" } else { "again" }
                );
                (
                    "200 OK",
                    serde_json::json!({ "ok": true, "number": number, "new": new }).to_string(),
                )
            }
            Err(e) => (
                "500 Internal Server Error",
                json_err(&format!("the number could not be stored: {e:#}")),
            ),
        }
    }

    fn upload(&self, r: &Request) -> (&'static str, String) {
        let Ok(text) = std::str::from_utf8(&r.body) else {
            return ("400 Bad Request", json_err("the body is not UTF-8 text"));
        };
        let sessions = match parse_export(text) {
            Ok(s) => s,
            Err(e) => return ("400 Bad Request", json_err(&e.to_string())),
        };
        let single = sessions.len() == 1;
        let mut stored = Vec::new();
        let mut code = None;
        for s in &sessions {
            match storage::store_upload(&self.dir, s, single.then_some(&r.body[..])) {
                Ok(name) => {
                    eprintln!(
                        "stored {} ({} episodes) as {}",
                        s.session_id,
                        s.episodes.len(),
                        name.display()
                    );
                    stored.push(name.display().to_string());
                    code = code.or(self.code_for(s));
                }
                Err(e) => {
                    return (
                        "500 Internal Server Error",
                        json_err(&format!("the upload could not be stored: {e:#}")),
                    );
                }
            }
        }
        let mut answer = serde_json::json!({ "ok": true, "stored": stored });
        if let Some(c) = code {
            answer["completion_code"] = c.into();
        }
        ("200 OK", answer.to_string())
    }

    fn piece(&self, r: &Request) -> (&'static str, String) {
        let Ok(text) = std::str::from_utf8(&r.body) else {
            return ("400 Bad Request", json_err("the body is not UTF-8 text"));
        };
        let piece = match Session::parse(text) {
            Ok(s) => s,
            Err(e) => return ("400 Bad Request", json_err(&e.to_string())),
        };
        let id = piece.session_id.clone();
        match storage::merge_piece(&self.dir, &self.merging, piece) {
            Ok((merged, session)) => {
                if merged.changed() {
                    eprintln!(
                        "merged into {id}: {} episodes, {} answers, {} copilots added ({} episodes in all)",
                        merged.episodes_added,
                        merged.answers_added,
                        merged.copilots_added,
                        session.episodes.len()
                    );
                }
                let mut answer = serde_json::json!({
                    "ok": true,
                    "episodes": session.episodes.len(),
                    "answers": session.answers.len(),
                    "copilots": session.copilots.len(),
                    "already_stored": merged.already_stored,
                    "complete": complete(&session),
                });
                if let Some(c) = self.code_for(&session) {
                    answer["completion_code"] = c.into();
                }
                ("200 OK", answer.to_string())
            }
            Err(PieceError::Conflict(m)) => {
                eprintln!("refused a piece of {id}: {m}");
                ("409 Conflict", json_err(&m))
            }
            Err(PieceError::Storage(e)) => (
                "500 Internal Server Error",
                json_err(&format!("the piece could not be stored: {e:#}")),
            ),
        }
    }
}
