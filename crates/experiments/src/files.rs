//! Files that appear whole or not at all (native only): every file the library writes for
//! a command (experiment records and tables, rehearsed sessions, trained weights) goes
//! through [`write_atomic`], so a crash or a full disk leaves the old file or none, never a
//! truncated one that a later run would read as data.
//!
//! The receiver's storage keeps its own writes (`receiver::files`), since it also syncs the
//! folder for each participant's record; see there.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[error("writing {}: {source}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    pub source: std::io::Error,
}

/// Writes `bytes` to a temporary file beside `path`, then renames it over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    use std::io::Write;
    let err = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    let folder = path.parent().filter(|d| !d.as_os_str().is_empty());
    let mut tmp = tempfile::Builder::new()
        .prefix(".")
        .suffix(".tmp")
        .tempfile_in(folder.unwrap_or(Path::new(".")))
        .map_err(err)?;
    tmp.write_all(bytes).map_err(err)?;
    tmp.persist(path).map_err(|e| err(e.error))?;
    Ok(())
}

/// A network's two files, `stem.safetensors` and `stem.json`, each written whole, with the
/// folder made first; returns their paths.
pub fn write_weights(
    stem: &Path,
    body: &[u8],
    json: &str,
) -> Result<(PathBuf, PathBuf), WriteError> {
    let (st, js) = (
        stem.with_extension("safetensors"),
        stem.with_extension("json"),
    );
    if let Some(dir) = st.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| WriteError {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    write_atomic(&st, body)?;
    write_atomic(&js, json.as_bytes())?;
    Ok((st, js))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_write_replaces_the_file_whole_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        write_atomic(&path, b"first").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["a.json"]);
    }

    #[test]
    fn weights_get_their_folder_and_both_files() {
        let dir = tempfile::tempdir().unwrap();
        let (st, js) = write_weights(&dir.path().join("new/net"), b"body", "{}").unwrap();
        assert_eq!(std::fs::read(st).unwrap(), b"body");
        assert_eq!(std::fs::read_to_string(js).unwrap(), "{}");
    }

    #[test]
    fn a_write_into_a_missing_folder_is_refused_and_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing/a.json");
        let e = write_atomic(&path, b"x").unwrap_err();
        assert_eq!(e.path, path);
        assert!(!path.exists());
    }
}
