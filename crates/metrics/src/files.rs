//! The one way a result file is written, and the reading and layering of JSON
//! configs (a key named twice in one object is an error, not "the last one
//! wins"): shared
//! by the runs (which write their summaries, curves and figures through it) and by
//! the tools that read and write results without the learner (`cargo xtask`).
//!
//! A file is written under a temporary name in its own folder (`.<stem>.XXXXXX.<ext>`,
//! so that the PNG encoder, which goes by the extension, accepts it), synced to
//! disk, renamed into place, and the folder synced. So a file that exists under
//! its own name is complete, and a kill at any instant leaves the previous
//! version or the new one, never neither.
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

/// The files a finished run owns besides `summary.json` (written after all of
/// them, so that it is the last word) and its final checkpoint (which the
/// checkpoint's own manifest checks), relative to the run's folder: a run whose
/// `summary.json` says it finished is whole only when every one is in place.
pub const FINISHED_RUN_FILES: [&str; 6] = [
    "config.json",
    "train_metrics.csv",
    "eval/trajectories.csv",
    "recording.rrd",
    "figures/visitation.png",
    "figures/training.png",
];

/// The manifest of a finished run's final checkpoint, relative to the run's
/// folder: written last of the checkpoint's files, so a checkpoint without it
/// is not whole.
pub const FINAL_CHECKPOINT_MANIFEST: &str = "checkpoints/final/manifest.json";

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

/// Parses JSON text as [`serde_json::from_str`] does, but refuses an object that
/// names a key twice (serde_json keeps the last), naming the key, line and column:
/// in a config, a duplicate key is a mistake whose one value silently goes unused.
///
/// ```
/// let e = metrics::files::parse_json("{\"train\": {\"n_envs\": 4,\n \"n_envs\": 8}}").unwrap_err();
/// assert_eq!(e.to_string(), "duplicate key `n_envs` at line 2 column 9");
/// ```
pub fn parse_json(text: &str) -> Result<serde_json::Value, serde_json::Error> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value = serde::de::DeserializeSeed::deserialize(Strict, &mut de)?;
    de.end()?;
    Ok(value)
}

/// A JSON value whose objects name each key once.
struct Strict;

impl<'de> serde::de::DeserializeSeed<'de> for Strict {
    type Value = serde_json::Value;

    fn deserialize<D: serde::Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_any(self)
    }
}

impl<'de> serde::de::Visitor<'de> for Strict {
    type Value = serde_json::Value;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E>(self, v: bool) -> Result<Self::Value, E> {
        Ok(v.into())
    }

    fn visit_i64<E>(self, v: i64) -> Result<Self::Value, E> {
        Ok(v.into())
    }

    fn visit_u64<E>(self, v: u64) -> Result<Self::Value, E> {
        Ok(v.into())
    }

    fn visit_f64<E>(self, v: f64) -> Result<Self::Value, E> {
        Ok(serde_json::Number::from_f64(v).map_or(serde_json::Value::Null, serde_json::Value::Number))
    }

    fn visit_str<E>(self, v: &str) -> Result<Self::Value, E> {
        Ok(v.into())
    }

    fn visit_string<E>(self, v: String) -> Result<Self::Value, E> {
        Ok(v.into())
    }

    fn visit_unit<E>(self) -> Result<Self::Value, E> {
        Ok(serde_json::Value::Null)
    }

    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut items = Vec::new();
        while let Some(item) = seq.next_element_seed(Strict)? {
            items.push(item);
        }
        Ok(serde_json::Value::Array(items))
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut object = serde_json::Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if object.contains_key(&key) {
                return Err(serde::de::Error::custom(format!("duplicate key `{key}`")));
            }
            let value = map.next_value_seed(Strict)?;
            object.insert(key, value);
        }
        Ok(serde_json::Value::Object(object))
    }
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
    fn a_key_named_twice_is_refused_at_any_depth_and_nothing_else_is() {
        use serde_json::json;
        let text = r#"{"a": 1, "b": [{"c": 2.5, "d": null}, true, "x"], "e": {"f": -3}}"#;
        assert_eq!(parse_json(text).unwrap(), serde_json::from_str::<serde_json::Value>(text).unwrap());
        assert_eq!(parse_json(r#"{"a": {"n": 1}, "b": {"n": 2}}"#).unwrap(), json!({"a": {"n": 1}, "b": {"n": 2}}));
        for (text, key) in
            [(r#"{"a": 1, "a": 2}"#, "a"), (r#"{"x": [{"k": 1, "k": 1}]}"#, "k"), (r#"{"o": {"p": {}, "p": 3}}"#, "p")]
        {
            let e = parse_json(text).unwrap_err().to_string();
            assert!(e.starts_with(&format!("duplicate key `{key}` at line 1 column")), "{text}: {e}");
        }
        assert!(parse_json("{} {}").is_err(), "trailing characters");
        // Numbers keep their value exactly, as serde_json's own parser gives them.
        let n = r#"{"lr": 0.0003, "big": 18446744073709551615, "neg": -9223372036854775808}"#;
        assert_eq!(parse_json(n).unwrap(), serde_json::from_str::<serde_json::Value>(n).unwrap());
    }

    #[test]
    fn an_overlay_replaces_leaves_and_lists_and_adds_keys() {
        use serde_json::json;
        let mut base = json!({"a": {"b": 1, "c": [1, 2]}, "d": 2});
        merge(&mut base, json!({"a": {"c": [3], "e": null}, "f": {"g": 1}}));
        assert_eq!(base, json!({"a": {"b": 1, "c": [3], "e": null}, "d": 2, "f": {"g": 1}}));
    }
}
