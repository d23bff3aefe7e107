//! The one way a result file is written, and the layering of JSON configs: shared
//! by the runs (which write their summaries, curves and figures through it) and by
//! the tools that read and write results without the learner (`cargo xtask`).
//!
//! A file is written under a temporary name in its own folder (`.<stem>.XXXXXX.<ext>`,
//! so that the PNG encoder and the Rerun file sink, which go by the extension,
//! accept it), synced to disk, renamed into place, and the folder synced. So a file
//! that exists under its own name is complete, and a kill at any instant leaves the
//! previous version or the new one, never neither.
//!
//! ```
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("summary.json");
//! metrics::files::write_atomic(&path, "{}").unwrap();
//! assert_eq!(std::fs::read_to_string(&path).unwrap(), "{}");
//! ```

use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// A file or folder that could not be read or written.
#[derive(Debug, thiserror::Error)]
#[error("{}: {source}", path.display())]
pub struct FileError {
    /// The file or folder.
    pub path: PathBuf,
    /// The operating system's error.
    pub source: std::io::Error,
}

impl FileError {
    /// `source` on `path`.
    pub fn new(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self { path: path.into(), source }
    }
}

/// The folder `path` is in (`.` for a bare file name).
pub fn parent(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Syncs a folder, so that a rename inside it survives a power cut.
pub fn sync_dir(dir: &Path) -> Result<(), FileError> {
    File::open(dir).and_then(|f| f.sync_all()).map_err(|e| FileError::new(dir, e))
}

/// A temporary path next to `path`, with the same extension. It is removed when
/// dropped unless persisted ([`persist`]).
pub fn temporary_next_to(path: &Path) -> Result<tempfile::TempPath, FileError> {
    let suffix = path.extension().map_or_else(String::new, |e| format!(".{}", e.to_string_lossy()));
    let prefix = format!(".{}.", path.file_stem().map_or_else(|| "file".into(), |s| s.to_string_lossy()));
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(&suffix);
    // The mode `File::create` would give (0666 less the umask), not a temporary
    // file's private 0600: the file is a result, for whoever may read the folder.
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    builder
        .tempfile_in(parent(path))
        .map(tempfile::NamedTempFile::into_temp_path)
        .map_err(|e| FileError::new(parent(path), e))
}

/// Moves a finished temporary file to `path`: synced, renamed, folder synced.
pub fn persist(tmp: tempfile::TempPath, path: &Path) -> Result<(), FileError> {
    File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| FileError::new(&*tmp, e))?;
    tmp.persist(path).map_err(|e| FileError::new(path, e.error))?;
    sync_dir(parent(path))
}

/// Writes `contents` to `path` atomically.
pub fn write_atomic(path: &Path, contents: impl AsRef<[u8]>) -> Result<(), FileError> {
    let tmp = temporary_next_to(path)?;
    let mut f = File::create(&tmp).map_err(|e| FileError::new(&*tmp, e))?;
    f.write_all(contents.as_ref()).map_err(|e| FileError::new(&*tmp, e))?;
    drop(f);
    persist(tmp, path)
}

/// Merges the JSON `overlay` into `base`: objects key by key, recursively; any
/// other value of the overlay (a number, a list, a string, `null`) replaces the
/// base's. This is how a design's config file lies over what its profile's
/// designs share.
///
/// ```
/// use serde_json::json;
/// let mut base = json!({"train": {"n_envs": 16, "seed": 0}, "shaping": {"kind": "vector_field"}});
/// metrics::files::merge(&mut base, json!({"train": {"n_envs": 4}, "shaping": "x"}));
/// assert_eq!(base, json!({"train": {"n_envs": 4, "seed": 0}, "shaping": "x"}));
/// ```
pub fn merge(base: &mut serde_json::Value, overlay: serde_json::Value) {
    match (base, overlay) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_written_whole_and_leaves_no_temporary_behind() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("summary.json");
        write_atomic(&path, "one").unwrap();
        write_atomic(&path, "two").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "two");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, ["summary.json"]);
    }

    #[test]
    fn a_write_into_a_missing_folder_names_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("no-such-folder");
        let e = write_atomic(&missing.join("summary.json"), "{}").unwrap_err();
        assert_eq!(e.path, missing);
    }

    #[test]
    fn the_temporary_name_is_hidden_and_keeps_the_extension() {
        let dir = tempfile::tempdir().unwrap();
        let tmp = temporary_next_to(&dir.path().join("figure.png")).unwrap();
        let name = tmp.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with(".figure.") && name.ends_with(".png"), "{name}");
    }

    #[cfg(unix)]
    #[test]
    fn results_get_the_mode_of_an_ordinary_new_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        File::create(dir.path().join("plain")).unwrap();
        write_atomic(&dir.path().join("summary.json"), "{}").unwrap();
        assert_eq!(mode(&dir.path().join("summary.json")), mode(&dir.path().join("plain")));
    }

    #[test]
    fn an_overlay_replaces_leaves_and_lists_and_adds_keys() {
        use serde_json::json;
        let mut base = json!({"a": {"b": 1, "c": [1, 2]}, "d": 2});
        merge(&mut base, json!({"a": {"c": [3], "e": null}, "f": {"g": 1}}));
        assert_eq!(base, json!({"a": {"b": 1, "c": [3], "e": null}, "d": 2, "f": {"g": 1}}));
    }
}
