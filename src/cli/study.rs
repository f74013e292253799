//! The researcher's commands: check a study file (and a participant URL), analyse exported
//! sessions, and receive uploads.
//!
//! Contract: `analyze` refuses a file that does not parse and names it (a truncated export is
//! never half-read); `receive` stores a session only after it parses, writes and syncs it
//! under a fresh name (never over an earlier upload) before answering 200, answers every
//! failure with a status, serves a bounded number of requests at once (503 past its queue,
//! never a crash), bounds each request's lines, size and time, and answers the page's CORS
//! preflight.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use shared_autonomy::study::analysis::{self, SceneAnalysis};
use shared_autonomy::study::record::{file_safe, parse_export};
use shared_autonomy::study::{Condition, Plan, Session, StudyDef};

use super::plot;

#[derive(clap::Args)]
pub struct CheckArgs {
    /// The study file (JSON).
    file: PathBuf,
    /// A participant URL's query string to apply, e.g. "episodes=2&alpha=0.5&participant=P3".
    #[arg(long, default_value = "")]
    params: String,
}

pub fn check(args: CheckArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.file)
        .with_context(|| format!("reading {}", args.file.display()))?;
    let def = StudyDef::parse(&text).with_context(|| format!("{}", args.file.display()))?;
    let params = shared_autonomy::study::query_pairs(&args.params);
    let def = def.with_params(&params)?;
    let participant = params
        .iter()
        .find(|(k, _)| k == "participant" || k == "PROLIFIC_PID")
        .map(|(_, v)| v.clone());
    let number = params
        .iter()
        .find(|(k, _)| k == "number")
        .map(|(_, v)| v.parse::<u64>().context("number must be a whole number"))
        .transpose()?;
    println!(
        "study '{}' ({}): {} practice episodes, {} per condition, alpha {}, counterbalance {}",
        def.id,
        def.scene.name(),
        def.practice_episodes,
        def.episodes_per_condition,
        def.alpha,
        def.counterbalance.name()
    );
    for n in 0..6u64 {
        let p = Plan::new(&def, n);
        println!("  participant number {n}: {}", order_text(&p));
    }
    if let Some(pid) = participant {
        let n = shared_autonomy::study::plan::participant_number(&pid, number);
        let p = Plan::new(&def, n);
        println!("participant '{pid}' is number {n}: {}", order_text(&p));
    }
    Ok(())
}

fn order_text(p: &Plan) -> String {
    p.order
        .iter()
        .map(|c| c.name())
        .collect::<Vec<_>>()
        .join(" -> ")
}

#[derive(clap::Args)]
pub struct AnalyzeArgs {
    /// Exported session files (JSON, one session or a list), or folders searched for them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Where the report, its JSON and the figures go.
    #[arg(long, default_value = "study-analysis")]
    out: PathBuf,
    /// Episodes per condition drawn in the trajectory figure.
    #[arg(long, default_value_t = 10)]
    paths: usize,
    /// The study file the sessions should have run: sessions of its id whose settings
    /// differ from it are named in the report (an edited link, an older version of the file).
    #[arg(long)]
    study: Option<PathBuf>,
}

fn collect_files(p: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    if p.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(p)
            .with_context(|| format!("reading {}", p.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        for e in entries {
            if e.is_dir() {
                collect_files(&e, out)?;
            } else if e.extension().is_some_and(|x| x == "json") {
                out.push(e);
            }
        }
    } else if p.exists() {
        out.push(p.to_path_buf());
    } else {
        bail!("{} does not exist", p.display());
    }
    Ok(())
}

pub fn analyze(args: AnalyzeArgs) -> Result<()> {
    let mut files = Vec::new();
    for p in &args.inputs {
        collect_files(p, &mut files)?;
    }
    if files.is_empty() {
        bail!("no .json files found in the inputs");
    }
    let mut sessions = Vec::new();
    for f in &files {
        let text =
            std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
        let s = parse_export(&text).with_context(|| {
            format!(
                "{} is not a study export (nothing was analysed; fix or remove the file)",
                f.display()
            )
        })?;
        sessions.extend(s);
    }
    let (sessions, notes) = analysis::dedupe(sessions);
    for n in &notes {
        eprintln!("note: {n}");
    }
    let incomplete: Vec<&Session> = sessions
        .iter()
        .filter(|s| s.completed_at.is_none())
        .collect();
    for s in &incomplete {
        eprintln!(
            "note: {} did not complete the study ({} episodes recorded); its episodes are included",
            s.session_id,
            s.episodes.len()
        );
    }
    let analyses = analysis::analyze(&sessions, args.paths);
    let mut report = shared_autonomy::study::report::report(&analyses);
    if let Some(path) = &args.study {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let def = StudyDef::parse(&text).with_context(|| format!("{}", path.display()))?;
        let mut differ = String::new();
        for s in sessions.iter().filter(|s| s.study.id == def.id) {
            let d = def.differences(&s.study);
            if !d.is_empty() {
                differ.push_str(&format!("- {}: {}\n", s.session_id, d.join("; ")));
            }
        }
        report.push_str(&if differ.is_empty() {
            format!("\nEvery session of '{}' ran the settings of {}.\n", def.id, path.display())
        } else {
            format!(
                "\n## Sessions of '{}' run with other settings than {} (study file vs session)\n\n{differ}",
                def.id,
                path.display()
            )
        });
    }
    print!("{report}");
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    std::fs::write(args.out.join("report.md"), &report)?;
    std::fs::write(
        args.out.join("analysis.json"),
        serde_json::to_string_pretty(&analyses)?,
    )?;
    std::fs::write(args.out.join("episodes.csv"), Session::csv(&sessions))?;
    for a in &analyses {
        figures(a, &args.out)?;
    }
    eprintln!(
        "{} sessions from {} files; report, analysis.json, episodes.csv and figures in {}",
        sessions.len(),
        files.len(),
        args.out.display()
    );
    Ok(())
}

fn figures(a: &SceneAnalysis, out: &Path) -> Result<()> {
    let scene = a.scene.name();
    let groups: Vec<String> = a
        .conditions
        .iter()
        .map(|c| c.condition.name().to_string())
        .collect();
    plot::grouped_bars(
        &out.join(format!("{scene}-rates.svg")),
        &format!("{scene}: success and crash rate per condition (mean ± s.e. over participants)"),
        "rate",
        &groups,
        &[
            (
                "success".into(),
                a.conditions
                    .iter()
                    .map(|c| (c.success_mean, c.success_se))
                    .collect(),
            ),
            (
                "crash".into(),
                a.conditions
                    .iter()
                    .map(|c| (c.crash_mean, c.crash_se))
                    .collect(),
            ),
        ],
    )?;
    plot::grouped_bars(
        &out.join(format!("{scene}-action-changes.svg")),
        &format!("{scene}: executed-action changes per step"),
        "changes per step",
        &groups,
        &[(
            "action changes".into(),
            a.conditions
                .iter()
                .map(|c| (c.action_change_mean, c.action_change_se))
                .collect(),
        )],
    )?;
    // Paths relative to the pad, so episodes of different terrains overlay.
    let rel = |p: &analysis::PathSample| -> Vec<(f64, f64)> {
        p.path
            .iter()
            .map(|q| (f64::from(q[0] - p.pad[0]), f64::from(q[1])))
            .collect()
    };
    let background: Vec<(f64, f64)> = a
        .paths
        .first()
        .map(|p| {
            p.terrain
                .iter()
                .map(|q| (f64::from(q[0] - p.pad[0]), f64::from(q[1])))
                .collect()
        })
        .unwrap_or_default();
    let groups: Vec<plot::PathGroup> = Condition::ALL
        .into_iter()
        .map(|c| {
            (
                c.name().to_string(),
                a.paths
                    .iter()
                    .filter(|p| p.condition == c)
                    .map(rel)
                    .collect(),
            )
        })
        .filter(|g: &plot::PathGroup| !g.1.is_empty())
        .collect();
    plot::paths_chart(
        &out.join(format!("{scene}-trajectories.svg")),
        &format!("{scene}: trajectories, x relative to the goal (terrain of the first)"),
        &background,
        &groups,
    )?;
    Ok(())
}

#[derive(clap::Args)]
pub struct ReceiveArgs {
    /// Where uploads are stored (one file per upload, under the study's id).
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
}

/// Requests served at once: a fixed pool of workers, started with the receiver, so no thread
/// is ever spawned (or fails to be) under load.
const WORKERS: usize = 32;
/// Connections accepted beyond the busy workers, waiting their turn; past this the receiver
/// answers 503 at once and stays up.
const QUEUE: usize = 64;
/// Connections waiting for their 503 beyond that; past this they are closed unanswered (the
/// page retries either way).
const BUSY_QUEUE: usize = 256;
/// The whole request (line, headers, body) must arrive within this, however it trickles.
const REQUEST_DEADLINE: Duration = Duration::from_secs(30);
/// A request line or header longer than this is refused (431), as are more headers than
/// `MAX_HEADERS`.
const MAX_LINE: u64 = 8 << 10;
const MAX_HEADERS: usize = 64;

pub fn receive(args: ReceiveArgs) -> Result<()> {
    std::fs::create_dir_all(&args.dir)
        .with_context(|| format!("creating {}", args.dir.display()))?;
    let listener = TcpListener::bind((args.host.as_str(), args.port))
        .with_context(|| format!("listening on {}:{}", args.host, args.port))?;
    let addr = listener.local_addr()?;
    println!(
        "receiving study uploads at http://{addr}/upload, storing them in {}",
        args.dir.display()
    );
    std::io::stdout().flush()?;
    let max_body = args.max_body_mib << 20;
    let (tx, rx) = std::sync::mpsc::sync_channel::<TcpStream>(QUEUE);
    let rx = std::sync::Arc::new(std::sync::Mutex::new(rx));
    for i in 0..WORKERS {
        let (rx, dir) = (rx.clone(), args.dir.clone());
        std::thread::Builder::new()
            .name(format!("upload-{i}"))
            .spawn(move || {
                loop {
                    let next = rx.lock().map(|r| r.recv());
                    let Ok(Ok(stream)) = next else { return };
                    if let Err(e) = serve(&stream, &dir, max_body) {
                        eprintln!("upload connection: {e:#}");
                    }
                }
            })
            .context("starting the upload workers")?;
    }
    // Refusals are answered off the accept loop, so a flood of them never stalls it; past
    // this queue too, a connection is closed unanswered.
    let (busy_tx, busy_rx) = std::sync::mpsc::sync_channel::<TcpStream>(BUSY_QUEUE);
    std::thread::Builder::new()
        .name("upload-busy".into())
        .spawn(move || {
            for stream in busy_rx {
                let _ = respond(
                    &stream,
                    "503 Service Unavailable",
                    &json_err("the receiver is busy; try again in a moment"),
                );
                linger(&stream);
            }
        })
        .context("starting the receiver")?;
    for stream in listener.incoming() {
        match stream {
            Ok(stream) => {
                if let Err(std::sync::mpsc::TrySendError::Full(stream)) = tx.try_send(stream) {
                    let _ = busy_tx.try_send(stream);
                }
            }
            // Out of descriptors, say: wait a little instead of spinning on accept.
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
    Ok(())
}

fn json_err(m: &str) -> String {
    serde_json::json!({ "ok": false, "error": m }).to_string()
}

fn respond(mut stream: &TcpStream, status: &str, body: &str) -> Result<()> {
    write!(
        stream,
        "HTTP/1.1 {status}\r\nAccess-Control-Allow-Origin: *\r\nAccess-Control-Allow-Methods: POST, OPTIONS, GET\r\nAccess-Control-Allow-Headers: Content-Type\r\nAccess-Control-Max-Age: 600\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )?;
    stream.flush()?;
    Ok(())
}

/// After an early answer: stop sending and read away what the client is still sending, for a
/// moment, so closing does not reset the connection before the client reads the answer.
fn linger(stream: &TcpStream) {
    let _ = stream.shutdown(std::net::Shutdown::Write);
    let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
    let mut sink = [0u8; 16 << 10];
    let mut left = 1usize << 20;
    let mut s = stream;
    while left > 0 {
        match s.read(&mut sink) {
            Ok(0) | Err(_) => break,
            Ok(n) => left = left.saturating_sub(n),
        }
    }
}

/// Reads from the connection until one deadline for the whole request, whatever the pace of
/// the bytes (a per-read timeout never ends a one-byte trickle).
struct DeadlineReader<'a> {
    stream: &'a TcpStream,
    end: Instant,
}

impl Read for DeadlineReader<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let left = self.end.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                "the request took too long",
            ));
        }
        self.stream.set_read_timeout(Some(left))?;
        let mut s = self.stream;
        s.read(buf)
    }
}

/// One line of at most `MAX_LINE` bytes; `None` if it is longer.
fn read_line(reader: &mut impl BufRead) -> std::io::Result<Option<String>> {
    let mut line = Vec::new();
    reader.take(MAX_LINE).read_until(b'\n', &mut line)?;
    if !line.ends_with(b"\n") && line.len() as u64 >= MAX_LINE {
        return Ok(None);
    }
    Ok(Some(String::from_utf8_lossy(&line).into_owned()))
}

/// Answers one request, then lingers so that an early answer (to a request not read to its
/// end) still reaches the client.
fn serve(stream: &TcpStream, dir: &Path, max_body: usize) -> Result<()> {
    let r = answer(stream, dir, max_body);
    linger(stream);
    r
}

/// Answers one request; every failure the client can still hear is answered with a status.
fn answer(stream: &TcpStream, dir: &Path, max_body: usize) -> Result<()> {
    let mut reader = BufReader::new(DeadlineReader {
        stream,
        end: Instant::now() + REQUEST_DEADLINE,
    });
    let too_long = || {
        respond(
            stream,
            "431 Request Header Fields Too Large",
            &json_err("a request line or header is too long, or there are too many headers"),
        )
    };
    let Some(line) = read_line(&mut reader)? else {
        return too_long();
    };
    let mut parts = line.split_whitespace();
    let method = parts.next().unwrap_or("").to_string();
    let path = parts.next().unwrap_or("").to_string();
    let (mut length, mut expect_continue, mut chunked) = (None::<usize>, false, false);
    let mut headers = 0;
    loop {
        let Some(h) = read_line(&mut reader)? else {
            return too_long();
        };
        if h.trim().is_empty() {
            break;
        }
        headers += 1;
        if headers > MAX_HEADERS {
            return too_long();
        }
        if let Some((k, v)) = h.split_once(':') {
            let (k, v) = (k.trim(), v.trim());
            if k.eq_ignore_ascii_case("content-length") {
                length = v.parse().ok();
            } else if k.eq_ignore_ascii_case("expect") {
                expect_continue = v.eq_ignore_ascii_case("100-continue");
            } else if k.eq_ignore_ascii_case("transfer-encoding") {
                chunked = !v.eq_ignore_ascii_case("identity");
            }
        }
    }
    match (method.as_str(), path.as_str()) {
        ("OPTIONS", _) => respond(stream, "204 No Content", ""),
        ("GET", "/health") => respond(stream, "200 OK", "{\"ok\":true}"),
        ("POST", "/upload") => {
            if chunked {
                return respond(
                    stream,
                    "411 Length Required",
                    &json_err("send the upload with a Content-Length, not chunked"),
                );
            }
            let Some(n) = length else {
                return respond(
                    stream,
                    "411 Length Required",
                    &json_err("Content-Length is required"),
                );
            };
            if n > max_body {
                return respond(
                    stream,
                    "413 Payload Too Large",
                    &json_err(&format!("the upload is larger than {} MiB", max_body >> 20)),
                );
            }
            if expect_continue {
                let mut s = stream;
                s.write_all(b"HTTP/1.1 100 Continue\r\n\r\n")?;
            }
            let mut body = vec![0u8; n];
            if let Err(e) = reader.read_exact(&mut body) {
                return respond(
                    stream,
                    "400 Bad Request",
                    &json_err(&format!("the body ended before its Content-Length ({e})")),
                );
            }
            let text = String::from_utf8_lossy(&body);
            let sessions = match parse_export(&text) {
                Ok(s) => s,
                Err(e) => return respond(stream, "400 Bad Request", &json_err(&e.to_string())),
            };
            let mut stored = Vec::new();
            for s in &sessions {
                match store(dir, s, &text, sessions.len() == 1) {
                    Ok(name) => {
                        eprintln!(
                            "stored {} ({} episodes) as {}",
                            s.session_id,
                            s.episodes.len(),
                            name.display()
                        );
                        stored.push(name.display().to_string());
                    }
                    Err(e) => {
                        return respond(
                            stream,
                            "500 Internal Server Error",
                            &json_err(&format!("the upload could not be stored: {e:#}")),
                        );
                    }
                }
            }
            respond(
                stream,
                "200 OK",
                &serde_json::json!({ "ok": true, "stored": stored }).to_string(),
            )
        }
        _ => respond(
            stream,
            "404 Not Found",
            &json_err("POST a session to /upload"),
        ),
    }
}

/// Stores one session under `DIR/STUDY/PARTICIPANT-MS-K.json`: written and synced under a
/// name no other upload uses, then linked to its final name, which fails rather than replace
/// an existing file (concurrent uploads of one participant each get their own), and the
/// folder is synced before the 200. A reader never sees half a file.
fn store(dir: &Path, s: &Session, original: &str, single: bool) -> Result<PathBuf> {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let study = file_safe(&s.study.id);
    // Validated studies never have such ids; the folder name is checked here all the same.
    if study.is_empty() || study.starts_with('.') {
        bail!("the study id '{}' cannot name a folder", s.study.id);
    }
    let sub = dir.join(study);
    std::fs::create_dir_all(&sub)?;
    let ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis())
        .unwrap_or(0);
    let body = if single {
        original.to_string()
    } else {
        serde_json::to_string(s)?
    };
    let who = file_safe(&s.participant);
    let tmp = sub.join(format!(
        ".upload-{}-{}.tmp",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .with_context(|| format!("creating {}", tmp.display()))?;
    f.write_all(body.as_bytes())?;
    f.sync_all()?;
    drop(f);
    let mut linked = None;
    for k in 0..10_000 {
        let name = sub.join(format!("{who}-{ms}-{k}.json"));
        match std::fs::hard_link(&tmp, &name) {
            Ok(()) => {
                linked = Some(name);
                break;
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(e).with_context(|| format!("naming {}", name.display()));
            }
        }
    }
    let _ = std::fs::remove_file(&tmp);
    let name = linked.with_context(|| format!("no free file name in {}", sub.display()))?;
    std::fs::File::open(&sub)?.sync_all()?;
    Ok(name)
}
