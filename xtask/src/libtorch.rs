//! The one place that knows where libtorch comes from.
//!
//! `tch` 0.26 needs libtorch 2.13. A user who set `LIBTORCH` (a libtorch 2.13 they
//! already have) is respected as is. Otherwise the PyPI wheel `torch==2.13.0` is
//! installed with pip into a virtual environment in the per-user cache (see
//! [`crate::python`]) — once, shared by every checkout — and cargo is pointed at it
//! with `LIBTORCH_USE_PYTORCH=1` and that environment's `python` first on the PATH,
//! which is how `torch-sys`'s build script finds it. The `sac-flow` build script
//! then bakes the library folder into every binary's RUNPATH, so nothing needs
//! `LD_LIBRARY_PATH` at run time. The wheel carries CUDA; it runs on the CPU when
//! no GPU is present.

use std::ffi::OsString;
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::python;

/// The torch release `tch` 0.26 is built against.
pub const TORCH_VERSION: &str = "2.13.0";

/// Environment variables that make cargo build `tch` against the right libtorch,
/// installing it first when needed.
pub fn cargo_env() -> Result<Vec<(&'static str, OsString)>> {
    if let Some(dir) = std::env::var_os("LIBTORCH") {
        let path = std::path::PathBuf::from(&dir);
        if !path.join("lib").is_dir() {
            bail!(
                "LIBTORCH is set to {}, which has no `lib` folder: point it at a libtorch {TORCH_VERSION} (the folder with `include/` and `lib/`), or unset it to let frontier install torch=={TORCH_VERSION} itself",
                path.display()
            );
        }
        eprintln!("frontier: using the libtorch in LIBTORCH={}", path.display());
        return Ok(vec![]);
    }
    let venv = venv()?;
    let bin = venv.python().parent().expect("python lives in bin/").to_path_buf();
    let mut path = OsString::from(bin.as_os_str());
    if let Some(old) = std::env::var_os("PATH") {
        path.push(":");
        path.push(old);
    }
    Ok(vec![("LIBTORCH_USE_PYTORCH", "1".into()), ("VIRTUAL_ENV", venv.root().into()), ("PATH", path)])
}

/// The virtual environment with `torch==2.13.0`, installed if needed.
pub fn venv() -> Result<python::Venv> {
    let venv = python::ensure(&format!("torch-{TORCH_VERSION}"), &[&format!("torch=={TORCH_VERSION}")])?;
    check_version(&venv)?;
    Ok(venv)
}

/// Fails with advice when the environment's torch is not the expected version.
fn check_version(venv: &python::Venv) -> Result<()> {
    let out = Command::new(venv.python())
        .args(["-c", "import torch; print(torch.__version__.split('+')[0]); print(torch.cuda.is_available())"])
        .output()
        .context("cannot run the torch environment's python")?;
    let text = String::from_utf8_lossy(&out.stdout);
    let mut lines = text.lines();
    let version = lines.next().unwrap_or("").trim().to_owned();
    if !out.status.success() || version != TORCH_VERSION {
        bail!(
            "the environment {} has torch {version:?}, expected {TORCH_VERSION} ({}); delete that folder and run `cargo xtask setup` again",
            venv.root().display(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let cuda = lines.next().is_some_and(|l| l.trim() == "True");
    eprintln!("frontier: libtorch {version} from {} (CUDA device available: {cuda})", venv.root().display());
    Ok(())
}
