//! Cross-crate tests of the workspace; the tests themselves are in `tests/tests/`.
//!
//! The one helper here finds the shipped configuration files.

use std::path::{Path, PathBuf};

/// The repository's `configs/` folder.
pub fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ lives in the workspace root").join("configs")
}

/// Reads and parses one JSON file of `configs/`, naming the file in any error.
pub fn read_config<T: serde::de::DeserializeOwned>(relative: &str) -> Result<T, String> {
    let path = configs_dir().join(relative);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}
