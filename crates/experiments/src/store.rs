//! An experiment's runs on disk (native only): each run's episodes as
//! `OUT/runs/NAME.jsonl`, beside `NAME.provenance.json` saying what made them; runs are
//! played in parallel (rayon) with a progress bar (indicatif), and a run whose complete
//! records were made the way it would be made now is read back instead of played again, so
//! an interrupted experiment resumes and the slices of a sharded one add up.
//!
//! Contract: a file appears whole or not at all (each is written to a temporary file in
//! the same folder and renamed into place), and a provenance record only once the records
//! it vouches for are there. Records are reused only when the crate version, the checkout's
//! commit (when both are known), the learner's hyperparameters and the run's spec all match.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{RunError, RunResult, RunSpec, learner_config, run};
use crate::files::{WriteError, write_atomic};
use sa_agent::dqn::DqnConfig;
use sa_episode::episode::EpisodeRecord;
use sa_sim::Preset;

/// Why records could not be read or written, or a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("starting {threads} worker threads: {source}")]
    Threads {
        threads: usize,
        source: rayon::ThreadPoolBuildError,
    },
    #[error("run {name}: {source}")]
    Run { name: String, source: RunError },
}

/// What made a run's records, saved beside them as `NAME.provenance.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub crate_version: String,
    /// `git rev-parse HEAD` where the command ran (with `+dirty` for uncommitted changes),
    /// when known.
    pub git_commit: Option<String>,
    pub preset: Preset,
    /// The learner's hyperparameters.
    pub hyperparameters: DqnConfig,
    pub seed: u64,
    pub spec: RunSpec,
}

/// The build and checkout this command runs from.
#[derive(Clone, Debug)]
pub struct Maker {
    pub crate_version: String,
    pub git_commit: Option<String>,
}

impl Maker {
    /// This build, and the git checkout of the working directory if there is one.
    pub fn here() -> Maker {
        let git = |args: &[&str]| {
            std::process::Command::new("git")
                .args(args)
                .stderr(std::process::Stdio::null())
                .output()
                .ok()
                .filter(|o| o.status.success())
                .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        };
        let git_commit = git(&["rev-parse", "HEAD"]).map(|c| {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty { format!("{c}+dirty") } else { c }
        });
        Maker {
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            git_commit,
        }
    }

    pub fn provenance(&self, spec: &RunSpec) -> Provenance {
        Provenance {
            crate_version: self.crate_version.clone(),
            git_commit: self.git_commit.clone(),
            preset: spec.preset,
            hyperparameters: learner_config(spec),
            seed: spec.seed,
            spec: spec.clone(),
        }
    }
}

/// Why saved records may not stand for the run asked for now; `None` when they may.
pub fn provenance_differs(saved: &Provenance, now: &Provenance) -> Option<String> {
    if saved.crate_version != now.crate_version {
        return Some(format!(
            "made by version {}, this is {}",
            saved.crate_version, now.crate_version
        ));
    }
    if let (Some(a), Some(b)) = (&saved.git_commit, &now.git_commit)
        && a != b
    {
        return Some(format!("made at commit {a}, this checkout is {b}"));
    }
    if saved.hyperparameters != now.hyperparameters {
        return Some("made with other learner hyperparameters".into());
    }
    if saved.spec != now.spec || saved.preset != now.preset || saved.seed != now.seed {
        return Some("made for another run specification".into());
    }
    None
}

/// What the output folder holds for a run.
#[derive(Debug)]
pub enum Saved {
    Missing,
    /// Complete records whose provenance matches the run asked for.
    Reusable(RunResult),
    /// Complete or not, made some other way: the reason.
    Stale(String),
}

/// The results of [`run_all`], in the specs' order.
pub struct Ran {
    pub results: Vec<RunResult>,
    /// How many were read back instead of played.
    pub reused: usize,
}

/// Plays `specs` on `threads` workers into `dir/runs`, reusing what is there; a progress
/// bar on stderr when it is a terminal.
pub fn run_all(
    specs: &[RunSpec],
    threads: usize,
    dir: &Path,
    made_by: &Maker,
) -> Result<Ran, StoreError> {
    let runs = dir.join("runs");
    std::fs::create_dir_all(&runs).map_err(|source| WriteError {
        path: runs.clone(),
        source,
    })?;
    // Runs counted in steps have an unknown number of episodes; the ETA guesses 500 steps
    // an episode for them.
    let total: u64 = specs
        .iter()
        .map(|s| {
            let train = match s.steps {
                Some(n) => (n / 500).min(u64::from(s.episodes)),
                None => u64::from(s.episodes),
            };
            train + s.eval.len() as u64 * u64::from(s.eval_episodes)
        })
        .sum();
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template(
            "[{bar:30}] {percent:>3}%  {pos}/{len} episodes, {msg}, {elapsed} elapsed, ETA {eta}",
        )
        .expect("a valid template")
        .progress_chars("#>-"),
    );
    let finished = AtomicUsize::new(0);
    let reused = AtomicUsize::new(0);
    let message = |f: usize| format!("{f}/{} runs", specs.len());
    bar.set_message(message(0));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|source| StoreError::Threads { threads, source })?;
    let results: Result<Vec<RunResult>, StoreError> = pool.install(|| {
        specs
            .par_iter()
            .map(|spec| {
                let now = made_by.provenance(spec);
                let r = match read_records(spec, dir, &now) {
                    // A run finished earlier (an interrupted invocation, another slice).
                    Saved::Reusable(r) => {
                        let n = r.records.len() + spec.eval.len() * spec.eval_episodes as usize;
                        bar.inc(n as u64);
                        reused.fetch_add(1, Ordering::Relaxed);
                        r
                    }
                    saved => {
                        if let Saved::Stale(why) = saved {
                            let line = format!(
                                "not reusing the saved {}: {why}; running it again",
                                spec.name()
                            );
                            // The bar draws nothing off a terminal, nor does its println.
                            if bar.is_hidden() {
                                eprintln!("{line}");
                            } else {
                                bar.println(line);
                            }
                        }
                        let r = run(spec, &|| bar.inc(1)).map_err(|source| StoreError::Run {
                            name: spec.name(),
                            source,
                        })?;
                        write_records(&r, dir, &now)?;
                        r
                    }
                };
                let f = finished.fetch_add(1, Ordering::Relaxed) + 1;
                bar.set_message(message(f));
                Ok(r)
            })
            .collect()
    });
    bar.finish_and_clear();
    Ok(Ran {
        results: results?,
        reused: reused.into_inner(),
    })
}

/// The records of a run already on disk, if complete and made as they would be now: runs
/// are deterministic for their spec.
pub fn read_records(spec: &RunSpec, dir: &Path, now: &Provenance) -> Saved {
    let runs = dir.join("runs");
    let prov_path = runs.join(format!("{}.provenance.json", spec.name()));
    let Ok(text) = std::fs::read_to_string(&prov_path) else {
        return if runs.join(format!("{}.jsonl", spec.name())).exists() {
            Saved::Stale("it has no provenance record (made by an older version)".into())
        } else {
            Saved::Missing
        };
    };
    let saved: Provenance = match serde_json::from_str(&text) {
        Ok(p) => p,
        Err(e) => return Saved::Stale(format!("its provenance record is unreadable ({e})")),
    };
    if let Some(why) = provenance_differs(&saved, now) {
        return Saved::Stale(why);
    }
    match read_complete(spec, dir) {
        Some(r) => Saved::Reusable(r),
        None => Saved::Stale("its records are incomplete".into()),
    }
}

/// A run's records when every episode it should have is there.
fn read_complete(spec: &RunSpec, dir: &Path) -> Option<RunResult> {
    let read_all = |name: &str| -> Option<Vec<EpisodeRecord>> {
        let text = std::fs::read_to_string(dir.join("runs").join(format!("{name}.jsonl"))).ok()?;
        text.lines()
            .map(serde_json::from_str)
            .collect::<Result<_, _>>()
            .ok()
    };
    let read = |name: String, n: u32| read_all(&name).filter(|recs| recs.len() == n as usize);
    let records = match spec.steps {
        None => read(spec.name(), spec.episodes)?,
        // Complete when its last episode crossed the step budget (or the episode cap is met).
        Some(budget) => read_all(&spec.name()).filter(|recs| {
            let steps: u64 = recs.iter().map(|r| u64::from(r.steps)).sum();
            let before_last = steps - recs.last().map_or(0, |r| u64::from(r.steps));
            (steps >= budget && before_last < budget) || recs.len() == spec.episodes as usize
        })?,
    };
    let evals = spec
        .eval
        .iter()
        .map(|&p| {
            Some((
                p,
                read(format!("{}-eval-{p}", spec.name()), spec.eval_episodes)?,
            ))
        })
        .collect::<Option<Vec<_>>>()?;
    Some(RunResult {
        spec: spec.clone(),
        records,
        evals,
    })
}

/// Writes a run's records, then its provenance.
pub fn write_records(r: &RunResult, dir: &Path, provenance: &Provenance) -> Result<(), StoreError> {
    let runs = dir.join("runs");
    let jsonl = |records: &[EpisodeRecord]| -> Vec<u8> {
        let mut text = String::new();
        for rec in records {
            text.push_str(&serde_json::to_string(rec).expect("records serialise"));
            text.push('\n');
        }
        text.into_bytes()
    };
    let name = r.spec.name();
    write_atomic(&runs.join(format!("{name}.jsonl")), &jsonl(&r.records))?;
    for (pilot, recs) in &r.evals {
        write_atomic(
            &runs.join(format!("{name}-eval-{pilot}.jsonl")),
            &jsonl(recs),
        )?;
    }
    let prov = serde_json::to_string_pretty(provenance).expect("provenance serialises");
    write_atomic(
        &runs.join(format!("{name}.provenance.json")),
        prov.as_bytes(),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CopilotSpec;
    use sa_episode::pilots::PilotKind;
    use sa_sim::SceneKind;

    fn spec(episodes: u32) -> RunSpec {
        RunSpec {
            scene: SceneKind::Lander,
            preset: Preset::Paper,
            pilot: PilotKind::Noisy,
            copilot: Some(CopilotSpec::raw(0.6)),
            episodes,
            steps: None,
            seed: 7,
            solo_asked_twice: false,
            eval: vec![PilotKind::Laggy],
            eval_episodes: 1,
        }
    }

    fn maker(commit: &str) -> Maker {
        Maker {
            crate_version: "0.1.0".into(),
            git_commit: Some(commit.into()),
        }
    }

    #[test]
    fn records_written_are_read_back_and_only_by_the_same_maker() {
        let dir = tempfile::tempdir().unwrap();
        let s = spec(2);
        let ran = run_all(std::slice::from_ref(&s), 1, dir.path(), &maker("abc")).unwrap();
        assert_eq!((ran.reused, ran.results[0].records.len()), (0, 2));
        let again = run_all(std::slice::from_ref(&s), 1, dir.path(), &maker("abc")).unwrap();
        assert_eq!(again.reused, 1);
        assert_eq!(
            serde_json::to_string(&again.results[0]).unwrap(),
            serde_json::to_string(&ran.results[0]).unwrap()
        );
        let now = maker("def").provenance(&s);
        match read_records(&s, dir.path(), &now) {
            Saved::Stale(why) => assert!(why.contains("commit abc"), "{why}"),
            other => panic!("{other:?}"),
        }
        // A spec of the same name asking for more episodes does not take them.
        let longer = spec(3);
        match read_records(&longer, dir.path(), &maker("abc").provenance(&longer)) {
            Saved::Stale(why) => assert!(why.contains("another run specification"), "{why}"),
            other => panic!("{other:?}"),
        }
        let leftovers: Vec<_> = std::fs::read_dir(dir.path().join("runs"))
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty(), "no temporary file is left behind");
    }

    #[test]
    fn truncated_records_are_stale_and_a_corrupt_provenance_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let s = spec(2);
        let m = maker("abc");
        run_all(std::slice::from_ref(&s), 1, dir.path(), &m).unwrap();
        let runs = dir.path().join("runs");
        let jsonl = runs.join(format!("{}.jsonl", s.name()));
        let text = std::fs::read_to_string(&jsonl).unwrap();
        std::fs::write(&jsonl, text.lines().next().unwrap()).unwrap();
        match read_records(&s, dir.path(), &m.provenance(&s)) {
            Saved::Stale(why) => assert!(why.contains("incomplete"), "{why}"),
            other => panic!("{other:?}"),
        }
        std::fs::write(runs.join(format!("{}.provenance.json", s.name())), "{").unwrap();
        match read_records(&s, dir.path(), &m.provenance(&s)) {
            Saved::Stale(why) => assert!(why.contains("unreadable"), "{why}"),
            other => panic!("{other:?}"),
        }
    }
}
