//! The researcher's commands: check a study file (and a participant URL) and analyse
//! exported sessions.
//!
//! Contract: `analyze` refuses a file that does not parse and names it (a truncated export is
//! never half-read). The receiver is `super::receiver`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use sa_study::log::{Arrival, parse_stored};
use sa_study::screen::{Received, screen};
use sa_study::{Plan, Session, StudyDef};
use sa_study::{analysis, approvals};

#[derive(clap::Args)]
pub struct CheckArgs {
    /// The study file (JSON).
    file: PathBuf,
    /// A participant URL's query string to apply, e.g. "episodes=2&alpha=0.5&participant=P3".
    #[arg(long, default_value = "")]
    params: String,
    /// Print the study as the page will run it (every field, defaults filled in) as JSON,
    /// instead of the summary.
    #[arg(long)]
    json: bool,
}

pub fn check(args: CheckArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.file)
        .with_context(|| format!("reading {}", args.file.display()))?;
    let def = StudyDef::parse(&text).with_context(|| format!("{}", args.file.display()))?;
    let params = sa_study::query_pairs(&args.params);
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
    if args.json {
        println!("{}", serde_json::to_string_pretty(&def)?);
        return Ok(());
    }
    println!(
        "study '{}' ({}): {} practice episodes, {} per condition, {}, counterbalance {}",
        def.id,
        def.scene.name(),
        def.practice_episodes,
        def.episodes_per_condition,
        if def.assist.takes_alpha() {
            format!("{} at alpha {}", def.assist, def.alpha)
        } else {
            format!("{} (no alpha)", def.assist)
        },
        def.counterbalance.name()
    );
    for n in 0..6u64 {
        let p = Plan::new(&def, n);
        println!("  participant number {n}: {}", order_text(&p));
    }
    if let Some(pid) = participant {
        let n = sa_study::plan::participant_number(&pid, number);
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
    /// Exported session files (JSON, one session or a list; or a jsPsych data export of the
    /// plugin's timeline), or folders searched for them.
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
    /// Count the sessions that show signs of a program (listed in the report and the
    /// approvals table either way); without it they are left out of the statistics.
    #[arg(long)]
    include_suspect: bool,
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
            } else if e.extension().is_some_and(|x| x == "json" || x == "jsonl") {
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
        bail!("no .json or .jsonl files found in the inputs");
    }
    let mut sessions = Vec::new();
    // The receiver's stamps of each session's pieces, by session (its longest log).
    let mut arrivals: HashMap<_, Vec<Arrival>> = HashMap::new();
    for f in &files {
        let text =
            std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
        let s = parse_stored(&f.to_string_lossy(), &text).with_context(|| {
            format!(
                "{} is not a study export (nothing was analysed; fix or remove the file)",
                f.display()
            )
        })?;
        for (s, a) in s {
            let kept = arrivals.entry(s.key()).or_default();
            if a.len() > kept.len() {
                *kept = a;
            }
            sessions.push(s);
        }
    }
    let rehearsed = sessions.iter().filter(|s| s.rehearsal.is_some()).count();
    if rehearsed > 0 && rehearsed < sessions.len() {
        bail!(
            "{rehearsed} of the {} sessions are rehearsals (simulated participants, from `sa rehearse`): they are never analysed with people's sessions; analyse them apart",
            sessions.len()
        );
    }
    if rehearsed > 0 {
        eprintln!(
            "note: these are rehearsed sessions, flown by simulated participants, not people"
        );
    }
    let (sessions, notes) = analysis::dedupe(sessions);
    for n in &notes {
        eprintln!("note: {n}");
    }
    for s in sessions.iter().filter(|s| s.completed_at.is_none()) {
        eprintln!(
            "note: {} did not complete the study ({} episodes recorded); its episodes are included",
            s.session_id,
            s.episodes.len()
        );
    }
    // Rehearsals are simulated by design: screening them would only say so.
    let suspects = if rehearsed > 0 {
        Vec::new()
    } else {
        let received: Vec<Received> = sessions
            .iter()
            .map(|s| Received {
                session: s,
                arrivals: arrivals.get(&s.key()).map_or(&[], Vec::as_slice),
            })
            .collect();
        screen(&received)
    };
    for x in &suspects {
        eprintln!(
            "note: {} looks flown by a program ({}); {}",
            x.session_id,
            x.signs
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("; "),
            if args.include_suspect {
                "counted (--include-suspect)"
            } else {
                "left out"
            }
        );
    }
    let suspect = |s: &Session| suspects.iter().any(|x| x.session_id == s.session_id);
    let studied: Vec<Session> = sessions
        .iter()
        .filter(|s| !s.pilot_run && !s.preview && (args.include_suspect || !suspect(s)))
        .cloned()
        .collect();
    let analyses = analysis::analyze_with(&studied, args.paths, &|def| {
        sa_game::solo::simulate(def).ok().flatten()
    });
    let mut report = sa_study::report::report(&analyses);
    report.push_str(&analysis::sessions_section(&sessions));
    if rehearsed == 0 {
        report.push_str(&sa_study::screen::section(&suspects, args.include_suspect));
    }
    if let Some(path) = &args.study {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let def = StudyDef::parse(&text).with_context(|| format!("{}", path.display()))?;
        let mut differ = String::new();
        for s in sessions.iter().filter(|s| s.study.id == def.id) {
            let d = def.differences(&s.study);
            if !d.is_empty() {
                // Ids and values come from the uploads: escaped, as the report's own are.
                let md = sa_study::report::md;
                differ.push_str(&format!("- {}: {}\n", md(&s.session_id), md(&d.join("; "))));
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
    std::fs::write(
        args.out.join("model.csv"),
        sa_study::scripts::model_csv(&analyses),
    )?;
    std::fs::write(
        args.out.join("analysis.R"),
        sa_study::scripts::analysis_r(&analyses),
    )?;
    std::fs::write(
        args.out.join("analysis.py"),
        sa_study::scripts::analysis_py(&analyses),
    )?;
    let table = approvals::approvals(&sessions, &suspects);
    std::fs::write(args.out.join("approvals.csv"), approvals::csv(&table))?;
    for a in &analyses {
        sa_figures::study::draw(a, &args.out)?;
    }
    eprintln!(
        "{} sessions from {} files; report, analysis.json, episodes.csv, approvals.csv, the model's data and scripts (model.csv, analysis.R, analysis.py) and figures in {}",
        sessions.len(),
        files.len(),
        args.out.display()
    );
    Ok(())
}
