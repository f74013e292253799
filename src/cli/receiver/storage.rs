//! What the receiver keeps on disk: whole uploads (one file each), sessions merged from
//! their pieces (one file per session), and the counterbalancing numbers it handed out.
//!
//! Contract: nothing is ever half-written where a reader looks. Every file is written and
//! synced under a temporary name, then given its final name (a hard link that refuses to
//! replace, for uploads; a rename over the older merged copy, which the new one contains,
//! for sessions), and its folder is synced before the caller answers 200. Temporary files
//! start with '.' and end in `.tmp`; those left by a receiver killed mid-write are removed
//! at start. Study folders are named by validated ids only (never '.', '..' or a path).

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result, bail};

use shared_autonomy::study::Session;
use shared_autonomy::study::definition::is_study_id;
use shared_autonomy::study::merge::{Merged, merge};
use shared_autonomy::study::record::file_safe;

/// The folder of a study's files, refusing an id that is not a folder name.
fn study_dir(dir: &Path, study: &str) -> Result<PathBuf> {
    // Validated studies never have such ids; the folder name is checked here all the same.
    if !is_study_id(study) {
        bail!("the study id '{}' cannot name a folder", cut(study));
    }
    let sub = dir.join(study);
    std::fs::create_dir_all(&sub)?;
    Ok(sub)
}

fn cut(s: &str) -> String {
    s.chars().take(80).collect()
}

/// A name no other write of this process uses.
fn temporary(sub: &Path, what: &str) -> PathBuf {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    sub.join(format!(
        ".{what}-{}-{}.tmp",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ))
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .with_context(|| format!("creating {}", path.display()))?;
    f.write_all(bytes)?;
    f.sync_all()?;
    Ok(())
}

fn sync_dir(dir: &Path) -> Result<()> {
    std::fs::File::open(dir)?.sync_all()?;
    Ok(())
}

/// Removes the temporary files a receiver killed mid-write left; returns how many.
pub fn sweep_temporary(dir: &Path) -> usize {
    let mut removed = 0;
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.filter_map(Result::ok) {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                stack.push(p);
            } else if name.starts_with('.')
                && name.ends_with(".tmp")
                && std::fs::remove_file(&p).is_ok()
            {
                removed += 1;
            }
        }
    }
    removed
}

/// Stores one uploaded session under `DIR/STUDY/PARTICIPANT-MS-K.json`, never over another
/// file (concurrent uploads of one participant each get their own). `body` is what was sent
/// when it held this session alone, else the session re-serialized.
pub fn store_upload(dir: &Path, s: &Session, body: Option<&[u8]>) -> Result<PathBuf> {
    let sub = study_dir(dir, &s.study.id)?;
    let ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis())
        .unwrap_or(0);
    let owned;
    let bytes = match body {
        Some(b) => b,
        None => {
            owned = serde_json::to_vec(s)?;
            &owned
        }
    };
    let who = file_safe(&s.participant);
    let tmp = temporary(&sub, "upload");
    write_synced(&tmp, bytes)?;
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
    sync_dir(&sub)?;
    Ok(name)
}

/// FNV-1a of a participant id: merged sessions of ids that sanitize alike keep apart.
fn id_hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Where a session's merged pieces live.
pub fn session_path(dir: &Path, s: &Session) -> Result<PathBuf> {
    let sub = study_dir(dir, &s.study.id)?.join("sessions");
    std::fs::create_dir_all(&sub)?;
    Ok(sub.join(format!(
        "{}-{:016x}.json",
        file_safe(&s.participant),
        id_hash(&s.participant)
    )))
}

/// Why a piece was not merged.
pub enum PieceError {
    /// It does not fit the stored session (another session's header, a changed item): 409.
    Conflict(String),
    /// The disk failed: 500.
    Storage(anyhow::Error),
}

/// Merges a piece into its session's file, one merge at a time (`lock`), and returns what it
/// added and the merged session.
pub fn merge_piece(
    dir: &Path,
    lock: &Mutex<()>,
    piece: Session,
) -> Result<(Merged, Session), PieceError> {
    let _guard = lock.lock().unwrap_or_else(|p| p.into_inner());
    let path = session_path(dir, &piece).map_err(PieceError::Storage)?;
    let mut base = match std::fs::read_to_string(&path) {
        Ok(text) => Session::parse(&text)
            .with_context(|| format!("the stored {} does not parse", path.display()))
            .map_err(PieceError::Storage)?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let mut empty = piece.header();
            empty.answers.clear();
            empty.consented_at = None;
            empty.instructed_at = None;
            empty.completed_at = None;
            empty.environment = None;
            empty
        }
        Err(e) => return Err(PieceError::Storage(e.into())),
    };
    let merged = merge(&mut base, piece).map_err(|e| PieceError::Conflict(e.to_string()))?;
    if merged.changed() || !path.exists() {
        let sub = path.parent().expect("a session file has a folder");
        let tmp = temporary(sub, "piece");
        let write = || -> Result<()> {
            write_synced(&tmp, &serde_json::to_vec(&base)?)?;
            std::fs::rename(&tmp, &path)?;
            sync_dir(sub)
        };
        if let Err(e) = write() {
            let _ = std::fs::remove_file(&tmp);
            return Err(PieceError::Storage(e));
        }
    }
    Ok((merged, base))
}

/// The counterbalancing numbers handed out, per study: loaded from `DIR/STUDY/assignments.tsv`
/// (one "number<TAB>participant" line per participant, appended and synced before the answer).
#[derive(Default)]
pub struct Assignments {
    studies: Mutex<HashMap<String, HashMap<String, u64>>>,
}

impl Assignments {
    /// The participant's number: the one handed out before, else the next.
    pub fn number(&self, dir: &Path, study: &str, participant: &str) -> Result<(u64, bool)> {
        let mut all = self.studies.lock().unwrap_or_else(|p| p.into_inner());
        let sub = study_dir(dir, study)?;
        let path = sub.join("assignments.tsv");
        if !all.contains_key(study) {
            let mut m = HashMap::new();
            match std::fs::read_to_string(&path) {
                Ok(text) => {
                    for (i, line) in text.lines().enumerate() {
                        // A torn last line (a crash mid-append) is skipped; its participant
                        // simply gets a new number.
                        let Some((n, p)) = line.split_once('\t') else {
                            continue;
                        };
                        let Ok(n) = n.parse::<u64>() else {
                            eprintln!(
                                "{}: line {} is not 'number<TAB>participant'",
                                path.display(),
                                i + 1
                            );
                            continue;
                        };
                        m.insert(unescape(p), n);
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
            }
            all.insert(study.to_string(), m);
        }
        let m = all.get_mut(study).expect("loaded above");
        if let Some(n) = m.get(participant) {
            return Ok((*n, false));
        }
        let n = m.values().max().map_or(0, |n| n + 1);
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        f.write_all(format!("{n}\t{}\n", escape(participant)).as_bytes())?;
        f.sync_all()?;
        sync_dir(&sub)?;
        m.insert(participant.to_string(), n);
        Ok((n, true))
    }
}

fn escape(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('\t', "\\t")
        .replace('\n', "\\n")
}

fn unescape(s: &str) -> String {
    let mut out = String::new();
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\\' {
            match chars.next() {
                Some('t') => out.push('\t'),
                Some('n') => out.push('\n'),
                Some(o) => out.push(o),
                None => {}
            }
        } else {
            out.push(c);
        }
    }
    out
}
