//! Python virtual environments in a per-user cache, made by the project itself.
//!
//! One place knows where they live: `$FRONTIER_CACHE_DIR`, else
//! `$XDG_CACHE_HOME/frontier`, else `~/.cache/frontier`. Each environment is keyed
//! by its name and pinned requirements, shared by every checkout, built in a
//! temporary folder and renamed into place only when `pip` succeeded, so an
//! interrupted install never leaves a half-made environment behind.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, bail};

/// The per-user cache folder of the project.
pub fn cache_dir() -> Result<PathBuf> {
    if let Some(dir) = std::env::var_os("FRONTIER_CACHE_DIR") {
        return Ok(PathBuf::from(dir));
    }
    if let Some(dir) = std::env::var_os("XDG_CACHE_HOME") {
        return Ok(PathBuf::from(dir).join("frontier"));
    }
    let home = std::env::var_os("HOME").context(
        "neither FRONTIER_CACHE_DIR, XDG_CACHE_HOME nor HOME is set: set FRONTIER_CACHE_DIR to a writable folder",
    )?;
    Ok(PathBuf::from(home).join(".cache").join("frontier"))
}

/// A ready virtual environment.
pub struct Venv {
    root: PathBuf,
}

impl Venv {
    /// Its Python interpreter.
    pub fn python(&self) -> PathBuf {
        self.root.join("bin").join("python")
    }

    /// Its folder.
    pub fn root(&self) -> &std::path::Path {
        &self.root
    }
}

/// The file inside a finished environment that records what was installed.
const MARKER: &str = "frontier-requirements.txt";

/// Returns the environment `name` with exactly `requirements` installed, creating
/// it first if needed (a few seconds to minutes, depending on the packages).
pub fn ensure(name: &str, requirements: &[&str]) -> Result<Venv> {
    let root = cache_dir()?.join(format!("venv-{name}"));
    let wanted = requirements.join("\n");
    if std::fs::read_to_string(root.join(MARKER)).is_ok_and(|have| have == wanted) {
        return Ok(Venv { root });
    }
    let python = find_python()?;
    let parent = root.parent().expect("a cache path has a parent");
    std::fs::create_dir_all(parent).with_context(|| format!("cannot create the cache folder {}", parent.display()))?;
    let tmp = parent.join(format!(".venv-{name}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    eprintln!("frontier: creating the Python environment {} ({})", root.display(), requirements.join(", "));
    let status = Command::new(&python)
        .args(["-m", "venv"])
        .arg(&tmp)
        .status()
        .with_context(|| format!("cannot run {}", python.display()))?;
    if !status.success() {
        let _ = std::fs::remove_dir_all(&tmp);
        bail!(
            "`{} -m venv` failed: install Python's venv module (Debian/Ubuntu: `apt install python3-venv`)",
            python.display()
        );
    }
    let pip = Command::new(tmp.join("bin").join("python"))
        .args(["-m", "pip", "install", "--disable-pip-version-check", "--no-input"])
        .args(requirements)
        .status()
        .context("cannot run pip in the new environment")?;
    if !pip.success() {
        let _ = std::fs::remove_dir_all(&tmp);
        bail!(
            "`pip install {}` failed: check that PyPI is reachable (or set PIP_INDEX_URL to a mirror) and that there is disk space in {}",
            requirements.join(" "),
            parent.display()
        );
    }
    std::fs::write(tmp.join(MARKER), &wanted)?;
    // venvs hard-code their path in scripts, but `bin/python -m …` works from any path.
    let _ = std::fs::remove_dir_all(&root);
    std::fs::rename(&tmp, &root).with_context(|| format!("cannot move {} to {}", tmp.display(), root.display()))?;
    Ok(Venv { root })
}

/// `python3` (or `python`) on the PATH, version 3.9 or newer.
fn find_python() -> Result<PathBuf> {
    for candidate in ["python3", "python"] {
        let Ok(out) = Command::new(candidate)
            .args(["-c", "import sys; print(sys.version_info[0] * 100 + sys.version_info[1])"])
            .output()
        else {
            continue;
        };
        let version: u32 = String::from_utf8_lossy(&out.stdout).trim().parse().unwrap_or(0);
        if out.status.success() && version >= 309 {
            return Ok(PathBuf::from(candidate));
        }
    }
    bail!("no Python 3.9+ found on the PATH: install it (Debian/Ubuntu: `apt install python3 python3-venv`)")
}
