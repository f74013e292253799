//! The researcher's commands: check a study file (and a participant URL), analyse exported
//! sessions, and receive uploads.
//!
//! Contract: `analyze` refuses a file that does not parse and names it (a truncated export is
//! never half-read); `receive` stores a session only after it parses, writes it atomically
//! under a fresh name (never over an earlier upload), and answers the page's CORS preflight.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};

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
    let report = shared_autonomy::study::report::report(&analyses);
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
}

/// Uploads larger than this are refused (a 30-minute session is a few megabytes).
const MAX_BODY: usize = 256 << 20;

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
    for stream in listener.incoming() {
        let Ok(stream) = stream else { continue };
        let dir = args.dir.clone();
        std::thread::spawn(move || {
            if let Err(e) = serve(stream, &dir) {
                eprintln!("upload connection: {e:#}");
            }
        });
    }
    Ok(())
}

fn respond(stream: &mut TcpStream, status: &str, body: &str) -> Result<()> {
    write!(
        stream,
        "HTTP/1.1 {status}\r\nAccess-Control-Allow-Origin: *\r\nAccess-Control-Allow-Methods: POST, OPTIONS, GET\r\nAccess-Control-Allow-Headers: Content-Type\r\nAccess-Control-Max-Age: 600\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )?;
    stream.flush()?;
    Ok(())
}

fn serve(mut stream: TcpStream, dir: &Path) -> Result<()> {
    stream.set_read_timeout(Some(std::time::Duration::from_secs(60)))?;
    let mut reader = BufReader::new(stream.try_clone()?);
    let mut line = String::new();
    reader.read_line(&mut line)?;
    let mut parts = line.split_whitespace();
    let method = parts.next().unwrap_or("").to_string();
    let path = parts.next().unwrap_or("").to_string();
    let mut length: Option<usize> = None;
    loop {
        let mut h = String::new();
        if reader.read_line(&mut h)? == 0 || h.trim().is_empty() {
            break;
        }
        if let Some((k, v)) = h.split_once(':')
            && k.trim().eq_ignore_ascii_case("content-length")
        {
            length = v.trim().parse().ok();
        }
    }
    let json_err = |m: &str| serde_json::json!({ "ok": false, "error": m }).to_string();
    match method.as_str() {
        "OPTIONS" => respond(&mut stream, "204 No Content", ""),
        "GET" if path == "/health" => respond(&mut stream, "200 OK", "{\"ok\":true}"),
        "POST" => {
            let Some(n) = length else {
                return respond(
                    &mut stream,
                    "411 Length Required",
                    &json_err("Content-Length is required"),
                );
            };
            if n > MAX_BODY {
                return respond(
                    &mut stream,
                    "413 Payload Too Large",
                    &json_err("the upload is too large"),
                );
            }
            let mut body = vec![0u8; n];
            reader.read_exact(&mut body).context("reading the upload")?;
            let text = String::from_utf8_lossy(&body);
            let sessions = match parse_export(&text) {
                Ok(s) => s,
                Err(e) => {
                    return respond(&mut stream, "400 Bad Request", &json_err(&e.to_string()));
                }
            };
            let mut stored = Vec::new();
            for s in &sessions {
                let name = store(dir, s, &text, sessions.len() == 1)?;
                eprintln!(
                    "stored {} ({} episodes) as {}",
                    s.session_id,
                    s.episodes.len(),
                    name.display()
                );
                stored.push(name.display().to_string());
            }
            respond(
                &mut stream,
                "200 OK",
                &serde_json::json!({ "ok": true, "stored": stored }).to_string(),
            )
        }
        _ => respond(
            &mut stream,
            "404 Not Found",
            &json_err("POST a session to /upload"),
        ),
    }
}

/// Writes to a temporary name then renames, so a reader never sees half a file; the name
/// carries the time and a counter, so a repeated upload never replaces an earlier one.
fn store(dir: &Path, s: &Session, original: &str, single: bool) -> Result<PathBuf> {
    let sub = dir.join(file_safe(&s.study.id));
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
    for k in 0..1000 {
        let name = sub.join(format!("{}-{ms}-{k}.json", file_safe(&s.participant)));
        if name.exists() {
            continue;
        }
        let tmp = sub.join(format!(".{}-{ms}-{k}.tmp", file_safe(&s.participant)));
        std::fs::write(&tmp, &body)?;
        std::fs::rename(&tmp, &name)?;
        return Ok(name);
    }
    bail!("could not find a free file name in {}", sub.display())
}
