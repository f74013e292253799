//! Writing files so that nothing is ever half-written where a reader looks.
//!
//! Contract: a new file is written and synced under a temporary name (starting with '.' and
//! ending in `.tmp`), then linked to its final name, which it never replaces, and its folder
//! is synced before the caller answers 200; temporary files left by a receiver killed
//! mid-write are removed at start ([`sweep_temporary`]). Appends ([`append_synced`]) are
//! synced before they return. Study folders are named by validated ids only.
//!
//! Hand-written rather than `tempfile`'s persist: the one rule the receiver needs, a
//! hard link that refuses to replace, is three calls.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use super::ReceiverError;
use sa_study::definition::is_study_id;

/// The longest study id the receiver makes a folder for.
pub const MAX_STUDY_ID: usize = 100;

/// FNV-1a of `s`: the participant part of a session log's name (ids that sanitize alike keep
/// apart) and the checksum of an assignment line. Not a defence: nothing here is secret.
pub fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Whether `study` may name a study folder here (a study id, at most [`MAX_STUDY_ID`]).
pub fn check_study_id(study: &str) -> Result<(), ReceiverError> {
    if !is_study_id(study) || study.len() > MAX_STUDY_ID {
        return Err(ReceiverError::Refused(format!(
            "'{}' is not a study id (letters, digits, '-', '_', '.', at most {MAX_STUDY_ID})",
            study.chars().take(40).collect::<String>()
        )));
    }
    Ok(())
}

/// The folder of a study's files (made if missing), refusing an id that is not a folder name.
pub fn study_dir(dir: &Path, study: &str) -> Result<PathBuf, ReceiverError> {
    check_study_id(study)?;
    let sub = dir.join(study);
    std::fs::create_dir_all(&sub)?;
    Ok(sub)
}

/// A name no other write of this process uses.
pub fn temporary(sub: &Path, what: &str) -> PathBuf {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    sub.join(format!(
        ".{what}-{}-{}.tmp",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ))
}

fn write_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

/// Writes `bytes` as a new file in `sub` under the first free name `name(k)` gives
/// (k = 0, 1, ...), never over another file; returns its path.
pub fn write_new(
    sub: &Path,
    bytes: &[u8],
    name: impl Fn(u32) -> String,
) -> Result<PathBuf, ReceiverError> {
    let tmp = temporary(sub, "upload");
    if let Err(e) = write_synced(&tmp, bytes) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e.into());
    }
    let mut linked = None;
    for k in 0..10_000 {
        let path = sub.join(name(k));
        match std::fs::hard_link(&tmp, &path) {
            Ok(()) => {
                linked = Some(path);
                break;
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(e.into());
            }
        }
    }
    let _ = std::fs::remove_file(&tmp);
    let path = linked.ok_or_else(|| {
        ReceiverError::Io(std::io::Error::other(format!(
            "no free file name in {}",
            sub.display()
        )))
    })?;
    sync_dir(sub)?;
    Ok(path)
}

/// Appends `bytes` to `path` (made if missing, its folder synced then) and syncs it.
pub fn append_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let new = !path.exists();
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    f.write_all(bytes)?;
    f.sync_data()?;
    if new && let Some(d) = path.parent() {
        sync_dir(d)?;
    }
    Ok(())
}

/// Cuts `path` back to `len` bytes (a torn last line), synced.
pub fn truncate(path: &Path, len: u64) -> std::io::Result<()> {
    let f = std::fs::OpenOptions::new().write(true).open(path)?;
    f.set_len(len)?;
    f.sync_all()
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

/// Bytes of the files under `dir`, per top-level folder (a study) and in all.
pub fn usage(dir: &Path) -> (std::collections::HashMap<String, u64>, u64) {
    let mut per = std::collections::HashMap::new();
    let mut total = 0;
    let Ok(rd) = std::fs::read_dir(dir) else {
        return (per, 0);
    };
    for e in rd.filter_map(Result::ok) {
        let p = e.path();
        if !p.is_dir() {
            continue;
        }
        let mut bytes = 0;
        let mut stack = vec![p.clone()];
        while let Some(d) = stack.pop() {
            for f in std::fs::read_dir(&d)
                .into_iter()
                .flatten()
                .filter_map(Result::ok)
            {
                match f.metadata() {
                    Ok(m) if m.is_dir() => stack.push(f.path()),
                    Ok(m) => bytes += m.len(),
                    Err(_) => {}
                }
            }
        }
        total += bytes;
        per.insert(e.file_name().to_string_lossy().into_owned(), bytes);
    }
    (per, total)
}
