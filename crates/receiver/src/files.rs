//! Writing files so that nothing is ever half-written where a reader looks.
//!
//! Contract: a new file is written and synced under a temporary name (starting with '.' and
//! ending in `.tmp`), then linked to its final name, which it never replaces, and its folder
//! is synced before the caller answers 200; temporary files left by a receiver killed
//! mid-write are removed at start ([`sweep_temporary`]). Appends ([`append_synced`]) are
//! synced before they return. Study folders are named by validated ids only.
//!
//! The temporary file and the link that refuses to replace are `tempfile`'s
//! (`persist_noclobber`).

use std::io::Write;
use std::path::{Path, PathBuf};

use super::ReceiverError;
use sa_sim::hash::Fnv1a;
use sa_study::definition::is_study_id;

/// The longest study id the receiver makes a folder for.
pub const MAX_STUDY_ID: usize = 100;

/// FNV-1a of `s` (the scenes' one, [`Fnv1a`]): the participant part of a session log's name
/// (ids that sanitize alike keep apart) and the checksum of an assignment line. Not a
/// defence: nothing here is secret.
pub fn fnv1a(s: &str) -> u64 {
    Fnv1a::of(s.as_bytes())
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
    // A hidden `.upload-*.tmp` (swept at start if a crash leaves it), synced, then linked
    // to the first free name by tempfile's `persist_noclobber`, which never replaces a file.
    let mut tmp = tempfile::Builder::new()
        .prefix(".upload-")
        .suffix(".tmp")
        .tempfile_in(sub)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    for k in 0..10_000 {
        let path = sub.join(name(k));
        match tmp.persist_noclobber(&path) {
            Ok(_) => {
                sync_dir(sub)?;
                return Ok(path);
            }
            Err(e) if e.error.kind() == std::io::ErrorKind::AlreadyExists => tmp = e.file,
            Err(e) => return Err(e.error.into()),
        }
    }
    Err(ReceiverError::Io(std::io::Error::other(format!(
        "no free file name in {}",
        sub.display()
    ))))
}

/// Appends `bytes` to `path` (made if missing, its folder synced then) and syncs it; on a
/// failure the file is cut back to what it held, so no part of `bytes` stays.
pub fn append_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let new = !path.exists();
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    let before = f.metadata()?.len();
    if let Err(e) = f.write_all(bytes).and_then(|()| f.sync_data()) {
        // A full disk once left part of the line here, and the next append, once space
        // freed, was glued to it: the session's log no longer read. The file goes back to
        // what it held (cutting frees space; it needs none).
        let _ = f.set_len(before).and_then(|()| f.sync_data());
        return Err(e);
    }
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
