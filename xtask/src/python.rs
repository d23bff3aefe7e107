//! Python virtual environments in a per-user cache, made by the project itself.
//!
//! One place knows where they live: `$FRONTIER_CACHE_DIR`, else
//! `$XDG_CACHE_HOME/frontier`, else `~/.cache/frontier`. Each environment is keyed
//! by its name and pinned requirements, shared by every checkout, built in a
//! temporary folder and renamed into place only when `pip` succeeded, so an
//! interrupted install never leaves a half-made environment behind. The scripts'
//! `#!` lines are rewritten to the final folder before the rename.

use std::path::{Path, PathBuf};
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

/// The environment the Python package is built, tested and measured in: the
/// build tool, the versions of its dependencies it is tested against, and
/// `PointMaze` (gymnasium-robotics on MuJoCo), an environment of someone else's.
pub const PACKAGE_ENV: [&str; 6] = [
    "maturin==1.16.0",
    "numpy==2.4.6",
    "gymnasium==1.4.0",
    "gymnasium-robotics==1.4.2",
    "mujoco==4.2.0",
    "pytest==9.2.0",
];

/// The Python package `frontier` (`python/`) built by `maturin develop` (in
/// release mode if `release`) from the workspace's build folder and installed,
/// editable, into its environment ([`PACKAGE_ENV`]), which is returned.
pub fn package(release: bool) -> Result<Venv> {
    let venv = ensure("python-package", &PACKAGE_ENV)?;
    let bin = venv.root().join("bin");
    let path = std::env::var_os("PATH").unwrap_or_default();
    let path = std::env::join_paths(std::iter::once(bin.clone()).chain(std::env::split_paths(&path)))?;
    let mut build = Command::new(bin.join("maturin"));
    build.args(["develop", "--locked", "--manifest-path"]).arg(crate::root().join("python").join("Cargo.toml"));
    if release {
        build.arg("--release");
    }
    build.env("VIRTUAL_ENV", venv.root()).env("PATH", &path).env("CARGO_TARGET_DIR", crate::target_dir());
    crate::run(build).context("the Python package did not build (`maturin develop`)")?;
    Ok(venv)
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
    ensure_with(name, requirements, &[])
}

/// [`ensure`], with `pip_args` (such as `--no-deps`) given to `pip install`; they
/// are part of what the environment is keyed by.
pub fn ensure_with(name: &str, requirements: &[&str], pip_args: &[&str]) -> Result<Venv> {
    let root = cache_dir()?.join(format!("venv-{name}"));
    let wanted = pip_args.iter().chain(requirements).copied().collect::<Vec<_>>().join("\n");
    if std::fs::read_to_string(root.join(MARKER)).is_ok_and(|have| have == wanted) {
        // Environments made by older versions of this code kept the temporary
        // folder's name in their scripts: repair them where they are.
        if let Some(old) = shebang_root(&root.join("bin").join("pip")).filter(|old| *old != root) {
            relocate(&root, &old, &root)?;
        }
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
    if !pip_install(&tmp.join("bin").join("python"), pip_args, requirements)? {
        let _ = std::fs::remove_dir_all(&tmp);
        bail!(
            "`pip install {}` failed: check that PyPI is reachable (or set PIP_INDEX_URL to a mirror) and that there is disk space in {}",
            requirements.join(" "),
            parent.display()
        );
    }
    // A venv names its own folder in its scripts' `#!` lines: point them at the
    // folder the environment is moved to, before it moves.
    relocate(&tmp, &tmp, &root)?;
    std::fs::write(tmp.join(MARKER), &wanted)?;
    let _ = std::fs::remove_dir_all(&root);
    std::fs::rename(&tmp, &root).with_context(|| format!("cannot move {} to {}", tmp.display(), root.display()))?;
    // The installed scripts must run where they now are.
    let pip = root.join("bin").join("pip");
    let ok = Command::new(&pip).arg("--version").output().is_ok_and(|o| o.status.success());
    if !ok {
        bail!("{} does not run after the install; remove {} and try again", pip.display(), root.display());
    }
    Ok(Venv { root })
}

/// Adds `requirements` (with their dependencies) to the finished environment
/// `venv`, once: the set `name` is recorded in the environment when `pip`
/// succeeded, and an interrupted install is simply run again next time (`pip`
/// keeps what it had finished).
pub fn add(venv: &Venv, name: &str, requirements: &[&str]) -> Result<()> {
    let marker = added_marker(venv, name);
    let wanted = requirements.join("\n");
    if std::fs::read_to_string(&marker).is_ok_and(|have| have == wanted) {
        return Ok(());
    }
    eprintln!("frontier: adding {} to the Python environment {}", requirements.join(", "), venv.root.display());
    if !pip_install(&venv.python(), &[], requirements)? {
        bail!(
            "`pip install {}` failed in {}: check that PyPI is reachable (or set PIP_INDEX_URL to a mirror) and that there is disk space",
            requirements.join(" "),
            venv.root.display()
        );
    }
    std::fs::write(&marker, &wanted).with_context(|| format!("cannot write {}", marker.display()))
}

/// Runs `python -m pip install` of `requirements` with `pip_args`, its output
/// shown; whether it succeeded.
fn pip_install(python: &Path, pip_args: &[&str], requirements: &[&str]) -> Result<bool> {
    let status = Command::new(python)
        .args(["-m", "pip", "install", "--disable-pip-version-check", "--no-input"])
        .args(pip_args)
        .args(requirements)
        .status()
        .with_context(|| format!("cannot run pip with {}", python.display()))?;
    Ok(status.success())
}

/// Where [`add`] records the set `name`.
fn added_marker(venv: &Venv, name: &str) -> PathBuf {
    venv.root.join(format!("frontier-{name}.txt"))
}

/// Whether the set `name` was added to `venv` ([`add`]).
pub fn added(venv: &Venv, name: &str) -> bool {
    added_marker(venv, name).is_file()
}

/// The environment folder a script's `#!…/bin/python…` line names, if it has one.
fn shebang_root(script: &Path) -> Option<PathBuf> {
    let text = std::fs::read(script).ok()?;
    let line = text.split(|&b| b == b'\n').next()?;
    let interpreter = std::str::from_utf8(line).ok()?.strip_prefix("#!")?;
    let bin = Path::new(interpreter.trim()).parent()?;
    (bin.file_name()? == "bin").then(|| bin.parent().map(Path::to_path_buf)).flatten()
}

/// Rewrites the text files in `dir/bin` that name the environment folder `from`
/// (script `#!` lines, the activation scripts) to name `to` instead.
fn relocate(dir: &Path, from: &Path, to: &Path) -> Result<()> {
    let (from, to) = (from.to_string_lossy().into_owned(), to.to_string_lossy().into_owned());
    let bin = dir.join("bin");
    for entry in std::fs::read_dir(&bin).with_context(|| format!("cannot read {}", bin.display()))? {
        let path = entry?.path();
        if path.is_symlink() || !path.is_file() {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(&path) else { continue }; // a binary
        if text.contains(&from) {
            std::fs::write(&path, text.replace(&from, &to))
                .with_context(|| format!("cannot rewrite {}", path.display()))?;
        }
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_are_pointed_at_the_folder_the_environment_ends_in() {
        let tmp = tempfile::tempdir().unwrap();
        let (old, new) = (tmp.path().join(".venv-x.partial-1"), tmp.path().join("venv-x"));
        std::fs::create_dir_all(old.join("bin")).unwrap();
        let script = old.join("bin").join("pip");
        std::fs::write(&script, format!("#!{}/bin/python3\nimport pip\n", old.display())).unwrap();
        std::fs::write(old.join("bin").join("binary"), [0xff_u8, 0xfe, 0x00]).unwrap();
        assert_eq!(shebang_root(&script), Some(old.clone()));
        relocate(&old, &old, &new).unwrap();
        assert_eq!(shebang_root(&script), Some(new.clone()));
        assert_eq!(std::fs::read(old.join("bin").join("binary")).unwrap(), [0xff, 0xfe, 0x00]);
    }
}
