//! `sa receive`: the arguments of the study receiver; everything it does is
//! [`sa_receiver`].

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};

use sa_receiver::serve::{Listen, run};
use sa_receiver::{Config, Receiver};
use sa_study::StudyDef;
use sa_study::definition::is_study_id;

#[derive(clap::Args)]
pub struct ReceiveArgs {
    /// Where uploads are stored: `DIR/STUDY/` holds whole uploads (one file each),
    /// `DIR/STUDY/sessions/` the sessions merged from pieces (one log each),
    /// `DIR/STUDY/assignments.tsv` the numbers handed out.
    #[arg(long, default_value = "uploads")]
    dir: PathBuf,
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// 0 picks a free port (printed).
    #[arg(long, default_value_t = 8787)]
    port: u16,
    /// A study file this receiver collects (repeatable): sessions of other studies are
    /// refused, and sessions are checked against its plan.
    #[arg(long = "study", value_name = "FILE")]
    studies: Vec<PathBuf>,
    /// Collect sessions of any study id (at most --max-studies), for trying studies out;
    /// no completion codes are answered for studies not given with --study.
    #[arg(long)]
    open: bool,
    #[arg(long, default_value_t = 16)]
    max_studies: usize,
    /// Uploads larger than this many MiB are refused (a 30-minute session is a few MiB).
    #[arg(long, default_value_t = 32)]
    max_body_mib: usize,
    /// Disk one study may fill, in MiB.
    #[arg(long, default_value_t = 2048)]
    max_study_mib: u64,
    /// Disk all studies may fill, in MiB.
    #[arg(long, default_value_t = 16384)]
    max_total_mib: u64,
    /// STUDY=CODE: the completion code of a study whose file withholds it
    /// (`completion_code_from_receiver`), answered to the upload or piece that completes a
    /// session of that study once the session's checks pass. Repeatable; the study must be
    /// given with --study.
    #[arg(long = "completion-code", value_name = "STUDY=CODE")]
    completion_codes: Vec<String>,
    /// New `/assign` requests one address may make in a burst, and per minute after it.
    #[arg(long, default_value_t = 30.0)]
    assign_burst: f64,
    #[arg(long, default_value_t = 10.0)]
    assign_per_minute: f64,
    /// `/upload` requests one address may make in a burst, and per minute after it (a
    /// participant uploads once at the end; a lab behind one address sends a few dozen).
    #[arg(long, default_value_t = 30.0)]
    upload_burst: f64,
    #[arg(long, default_value_t = 6.0)]
    uploads_per_minute: f64,
    /// `/piece` requests one address may make in a burst, and per second after it.
    #[arg(long, default_value_t = 300.0)]
    piece_burst: f64,
    #[arg(long, default_value_t = 20.0)]
    pieces_per_second: f64,
    /// Seconds any request may take before its pace counts (see --min-rate-kib).
    #[arg(long, default_value_t = 10.0)]
    grace_s: f64,
    /// KiB per second a request must average past the grace: slow uploads finish, trickles
    /// are answered 408.
    #[arg(long, default_value_t = 8)]
    min_rate_kib: usize,
    /// The least share of real time a session's play may have taken to earn its code: its
    /// pieces, timed by the receiver as they come, must have arrived no faster than this
    /// share of the play they hold (0 to 1; 0 turns the check off, for tests of other
    /// things).
    #[arg(long, default_value_t = 0.8)]
    pace: f64,
    /// A site (`https://lab.example.org`, as browsers send it in `Origin`) whose study
    /// pages may use the receiver; repeatable. Requests from other sites' pages are refused
    /// (403) and their answers are not readable there. Without it no page may (tools that
    /// send no `Origin`, such as curl, still can).
    #[arg(long = "allow-origin", value_name = "ORIGIN")]
    allow_origins: Vec<String>,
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
    for o in &args.allow_origins {
        let rest = o
            .strip_prefix("https://")
            .or_else(|| o.strip_prefix("http://"));
        if rest.is_none_or(|r| r.is_empty() || r.contains('/')) {
            bail!(
                "--allow-origin '{o}': a site as browsers name it, such as https://lab.example.org (no path)"
            );
        }
    }
    if args.allow_origins.is_empty() {
        // Not eprintln!: a receiver whose stderr is closed must still start.
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "note: no site's pages may use this receiver; name the study's site with --allow-origin"
        );
    }
    if !(0.0..=1.0).contains(&args.pace) {
        bail!("--pace must be in [0, 1], got {}", args.pace);
    }
    let mut studies = Vec::new();
    for p in &args.studies {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        studies.push(StudyDef::parse(&text).with_context(|| p.display().to_string())?);
    }
    let receiver = Receiver::new(Config {
        dir: args.dir.clone(),
        studies,
        open: args.open,
        max_studies: args.max_studies,
        codes,
        max_study_bytes: args.max_study_mib << 20,
        max_total_bytes: args.max_total_mib << 20,
        max_sessions_per_upload: 16,
        assign_rate: (args.assign_burst, args.assign_per_minute / 60.0),
        upload_rate: (args.upload_burst, args.uploads_per_minute / 60.0),
        piece_rate: (args.piece_burst, args.pieces_per_second),
        pace: args.pace,
        allow_origins: args.allow_origins.clone(),
    })?;
    let dir = args.dir.clone();
    run(
        receiver,
        Listen {
            host: args.host,
            port: args.port,
            max_body: args.max_body_mib << 20,
            grace: Duration::from_secs_f64(args.grace_s.max(0.1)),
            min_rate: args.min_rate_kib.max(1) << 10,
        },
        |addr| {
            // The first line, read by scripts and tests for the address; a closed stdout
            // must not stop the receiver.
            let mut out = std::io::stdout();
            let _ = writeln!(
                out,
                "receiving study uploads at http://{addr}/upload (pieces at /piece, numbers at /assign), storing them in {}",
                dir.display()
            );
            let _ = out.flush();
        },
    )
    .context("the receiver stopped")
}
