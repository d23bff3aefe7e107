//! What the two binaries check of their arguments and how they move a finished
//! run into place: plain folder names, seed ranges, and the `.partial` sibling a
//! run is made in so that the one it replaces stays until it is complete.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};

/// The most seeds one command runs.
pub const MAX_SEEDS: u64 = 10_000;

/// A scenario or profile name becomes part of paths: it must be one plain folder
/// name, never a way out of `--configs` or `--out`.
pub fn check_name(flag: &str, name: &str) -> Result<()> {
    let plain = !name.is_empty()
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if !plain {
        bail!("{flag}: expected a plain folder name (letters, digits, `-`, `_`), got `{name}`");
    }
    Ok(())
}

/// The seeds `first, …, first + count − 1`, refused when they would overflow.
pub fn seed_range(first: u64, count: u64) -> Result<std::ops::Range<u64>> {
    if count == 0 || count > MAX_SEEDS {
        bail!("--seeds: expected 1 to {MAX_SEEDS}, got {count}");
    }
    let end = first
        .checked_add(count)
        .ok_or_else(|| anyhow!("--first-seed {first} --seeds {count}: the last seed would pass {}", u64::MAX))?;
    Ok(first..end)
}

/// The sibling a run is trained in when `--force` replaces an existing one: the
/// old run stays in place until the new one is complete.
pub fn partial_dir(dir: &Path) -> PathBuf {
    let name = dir.file_name().map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
    dir.with_file_name(format!("{name}.partial"))
}

/// Swaps the finished run in `partial` with the old one in `dir` (in one step on
/// Linux), then deletes the old one.
pub fn replace_run(partial: &Path, dir: &Path) -> Result<()> {
    if !dir.exists() {
        return std::fs::rename(partial, dir).with_context(|| format!("cannot move {} into place", partial.display()));
    }
    crate::rundir::exchange(partial, dir).map_err(|e| anyhow!(e))?;
    std::fs::remove_dir_all(partial)
        .with_context(|| format!("cannot remove the replaced run, now in {}", partial.display()))
}
