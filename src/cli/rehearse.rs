//! `sa rehearse`: arguments, the progress bar and the files; the protocol, the parallel
//! cohort, the replay's check and the statistics are the library's (`game::rehearsal`,
//! `game::protocol`, `study::power`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use sa_experiments::files::write_atomic;
use sa_game::protocol::verify_session;
use sa_game::rehearsal::{Model, cohort};
use sa_game::solo::{simulate, study_copilot};
use sa_study::record::Session;
use sa_study::{StudyDef, analysis, power};

#[derive(Args)]
pub struct RehearseArgs {
    /// The study file to rehearse (as served to participants).
    #[arg(required_unless_present = "replay")]
    study: Option<PathBuf>,
    /// Simulated participants (numbered 0..N, so counterbalancing alternates).
    #[arg(long, default_value_t = 12)]
    participants: u32,
    /// The participant model: keyboard[:key=value,...] (reaction_ms, decision_hz, noop_key,
    /// idle, idle_s, lapse, lapse_s: a number or a range LO..HI; practice_learning), or a
    /// simulated pilot (laggy, noisy, none, optimal, ...).
    #[arg(long, default_value = "keyboard")]
    pilot: String,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where the sessions go (DIR/STUDY/R000.json, ...), in the format the page exports;
    /// `sa analyze DIR` makes the report. Must not hold a rehearsal of this study already.
    #[arg(long, default_value = "rehearsal")]
    out: PathBuf,
    /// Also print the power at 4, 8, 12 and 24 participants of the paper's ANOVA, the ANOVA
    /// over every compared condition and the mixed model, from a pool of fresh participants
    /// (seeds after --seed) resampled within each counterbalanced order.
    #[arg(long)]
    power: bool,
    /// Participants in the power pool.
    #[arg(long, default_value_t = 24)]
    power_pool: u32,
    /// Resamplings per group size.
    #[arg(long, default_value_t = 2000)]
    power_draws: u32,
    /// Of those, how many also fit the mixed model (each group's two models take
    /// milliseconds where its ANOVAs take microseconds).
    #[arg(long, default_value_t = 200)]
    power_glmm_draws: u32,
    /// Instead of rehearsing: play a recorded session (a page's JSON export) again from its
    /// recorded keys and say whether every record and the copilot come out bit for bit.
    #[arg(long, conflicts_with_all = ["power"])]
    replay: Option<PathBuf>,
}

fn read_study(path: &Path) -> Result<StudyDef> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    StudyDef::parse(&text).with_context(|| format!("{} is not a valid study file", path.display()))
}

/// A cohort of `n` with a progress bar and its ETA.
fn run_cohort(
    def: &StudyDef,
    model: &Model,
    spec: &str,
    seed: u64,
    n: u32,
    what: &str,
) -> Result<Vec<Session>> {
    let bar = ProgressBar::new(u64::from(n)).with_message(what.to_string());
    bar.set_style(
        ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} participants, {elapsed} (ETA {eta})",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    let sessions = cohort(def, model, spec, seed, n, &|| bar.inc(1));
    bar.finish_and_clear();
    Ok(sessions?)
}

pub fn rehearse(args: RehearseArgs) -> Result<()> {
    if let Some(file) = &args.replay {
        return replay(file);
    }
    let def = read_study(
        args.study
            .as_deref()
            .expect("clap requires it without --replay"),
    )?;
    let model = Model::parse(&args.pilot).with_context(|| format!("--pilot {}", args.pilot))?;
    if args.participants == 0 {
        bail!("--participants must be at least 1");
    }
    if args.power && args.power_pool < 4 {
        bail!("--power-pool must be at least 4");
    }
    if study_copilot(&def)?.is_none() {
        bail!(
            "the study's copilot is the file '{}', which only a page fetches; rehearse with \"copilot\": \"shipped\"",
            def.copilot
        );
    }
    let dir = args.out.join(&def.id);
    if dir.exists() && std::fs::read_dir(&dir)?.next().is_some() {
        bail!(
            "{} already holds a rehearsal of {}; choose another --out (nothing was written)",
            dir.display(),
            def.id
        );
    }
    let started = std::time::Instant::now();
    let sessions = run_cohort(
        &def,
        &model,
        &args.pilot,
        args.seed,
        args.participants,
        "rehearsing",
    )?;
    let took = started.elapsed().as_secs_f64();
    std::fs::create_dir_all(&dir).with_context(|| format!("making {}", dir.display()))?;
    for s in &sessions {
        write_atomic(
            &dir.join(format!("{}.json", s.participant)),
            &serde_json::to_vec(s)?,
        )?;
    }
    let episodes: usize = sessions.iter().map(|s| s.episodes.len()).sum();
    println!(
        "{} simulated participants ({}, seed {}) rehearsed {} in {took:.1} s: {episodes} episodes, written to {}",
        sessions.len(),
        args.pilot,
        args.seed,
        def.id,
        dir.display()
    );
    let analyses = analysis::analyze_with(&sessions, 0, &|d| simulate(d).ok().flatten());
    for a in &analyses {
        print!("{}", power::rehearsal_summary(a));
    }
    if args.power {
        let pool = run_cohort(
            &def,
            &model,
            &args.pilot,
            args.seed.wrapping_add(1),
            args.power_pool,
            "the power pool",
        )?;
        let rows = power::resampled(
            &pool,
            &[4, 8, 12, 24],
            args.power_draws,
            args.power_glmm_draws,
            args.seed,
        )?;
        print!(
            "{}",
            power::resampled_table(&rows, args.power_pool, args.power_draws)
        );
    }
    println!("Report: sa analyze {}", args.out.display());
    Ok(())
}

/// `--replay`: the recorded session played again from its recorded keys.
fn replay(file: &Path) -> Result<()> {
    let text =
        std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    // A page's export (one session), or a jsPsych data export of the plugin's timeline.
    let sessions = if sa_study::jspsych::is_export(&text) {
        sa_study::jspsych::sessions(&text)
            .with_context(|| format!("{} is not a readable jsPsych export", file.display()))?
    } else {
        vec![
            Session::parse(&text)
                .with_context(|| format!("{} is not a session export", file.display()))?,
        ]
    };
    for s in &sessions {
        let learner = verify_session(s)?;
        println!(
            "{}: {} episodes and {} copilot snapshots replay bit for bit; learner {}",
            s.session_id,
            s.episodes.len(),
            s.copilots.len(),
            learner.fingerprint()
        );
    }
    Ok(())
}
