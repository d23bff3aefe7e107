//! The one place that knows where libtorch comes from.
//!
//! `tch` 0.26 needs libtorch 2.13. A user who set `LIBTORCH` (a libtorch 2.13 they
//! already have), or `LIBTORCH_USE_PYTORCH` (a Python with that torch first on
//! the PATH), is respected as is. Otherwise the PyPI wheel `torch==2.13.0` is
//! installed with pip into a virtual environment in the per-user cache (see
//! [`crate::python`]) — once, shared by every checkout — without the CUDA
//! packages it depends on (cuDNN, cuBLAS, NCCL, Triton: 2.2 GB to download that
//! the CPU never loads), but for the CUDA runtime and profiler interface that
//! `libtorch_cpu.so` itself links. Cargo is pointed (`LIBTORCH`) at a *view* of
//! the wheel's libtorch, a folder beside it with its headers and its CPU
//! libraries only: `tch` links what it finds, so the binaries need no CUDA
//! library to start. The `sac-flow` build script then bakes the view's library
//! folder into every binary's RUNPATH, so nothing needs `LD_LIBRARY_PATH` at run
//! time.
//!
//! `cargo xtask setup --cuda` adds the CUDA packages to the same environment
//! (pip resolves them from the wheel's own requirements); `--device cuda` then
//! loads `libtorch_cuda.so` from the wheel at start-up (`sac_flow::load_cuda`).
//! Importing `torch` in Python needs them too, so the PyTorch peer of the SAC
//! benchmark asks for them.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::python;

/// The torch release `tch` 0.26 is built against.
pub const TORCH_VERSION: &str = "2.13.0";

/// What the CPU environment installs, with `--no-deps`: the wheel, and the two
/// CUDA libraries `libtorch_cpu.so` names among its own dependencies (the CUDA
/// runtime and CUPTI, 5 MB; without them it does not load). The versions are
/// those `torch==2.13.0` pins through `cuda-toolkit==13.0.3`.
const CPU_PACKAGES: [&str; 3] = ["torch==2.13.0", "nvidia-cuda-runtime==13.0.96", "nvidia-cuda-cupti==13.0.85"];

/// The libraries of the wheel's `torch/lib` that the view holds: what `tch` links
/// (`torch_cpu`, `torch`, `c10`) and what they load.
const VIEW_LIBRARIES: [&str; 5] = ["libc10.so", "libtorch_cpu.so", "libtorch.so", "libgomp.so.1", "libshm.so"];

/// The view's folder, inside the environment's `site-packages` beside `torch/`
/// (so that the libraries' own `$ORIGIN/../../nvidia/…` search paths find the
/// CUDA runtime from the view as from the wheel).
const VIEW: &str = "frontier-libtorch-cpu";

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
    if std::env::var_os("LIBTORCH_USE_PYTORCH").is_some() {
        eprintln!("frontier: using the torch of the `python` on the PATH (LIBTORCH_USE_PYTORCH is set)");
        return Ok(vec![]);
    }
    let (venv, site) = installed()?;
    Ok(vec![("LIBTORCH", view(&venv, &site)?.into())])
}

/// The virtual environment with `torch==2.13.0` for the CPU, installed if needed.
pub fn venv() -> Result<python::Venv> {
    Ok(installed()?.0)
}

/// [`venv`] and its `site-packages`, the torch version checked on the way.
fn installed() -> Result<(python::Venv, PathBuf)> {
    let venv = python::ensure_with(&format!("torch-{TORCH_VERSION}-cpu"), &CPU_PACKAGES, &["--no-deps"])?;
    // The environment of earlier versions of this project, with every CUDA package.
    let old = python::cache_dir()?.join(format!("venv-torch-{TORCH_VERSION}"));
    if old.is_dir() {
        eprintln!("frontier: {} (5 GB) is no longer used; delete it to free the space", old.display());
    }
    let site = check_version(&venv)?;
    Ok((venv, site))
}

/// [`venv`] with the CUDA packages added (2.2 GB to download, once): what
/// `--device cuda` and `import torch` need.
pub fn venv_with_cuda() -> Result<python::Venv> {
    let venv = venv()?;
    python::add(&venv, "cuda", &[&format!("torch=={TORCH_VERSION}")])?;
    Ok(venv)
}

/// The CPU view of the wheel's libtorch (see the module docs), made if needed:
/// `include` and `lib/<each of VIEW_LIBRARIES>` as links into `torch/`, and the
/// `build-version` file `tch` checks. It is made beside its final place and
/// renamed into it, so an interrupted set-up never leaves half a view.
fn view(venv: &python::Venv, site: &Path) -> Result<PathBuf> {
    make_view(site)
        .map_err(|e| anyhow::anyhow!("{e:#}: delete {} and run `cargo xtask setup` again", venv.root().display()))
}

/// The view in the folder `site` (a `site-packages` holding `torch/`).
fn make_view(site: &Path) -> Result<PathBuf> {
    let view = site.join(VIEW);
    if view.join("build-version").is_file() {
        return Ok(view);
    }
    let torch = site.join("torch");
    let tmp = site.join(format!(".{VIEW}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let make = || -> std::io::Result<()> {
        std::fs::create_dir_all(tmp.join("lib"))?;
        std::os::unix::fs::symlink(Path::new("..").join("torch").join("include"), tmp.join("include"))?;
        for lib in VIEW_LIBRARIES {
            if !torch.join("lib").join(lib).is_file() {
                return Err(std::io::Error::other(format!("{} is missing", torch.join("lib").join(lib).display())));
            }
            std::os::unix::fs::symlink(Path::new("../../torch/lib").join(lib), tmp.join("lib").join(lib))?;
        }
        std::fs::write(tmp.join("build-version"), format!("{TORCH_VERSION}\n"))?;
        std::fs::rename(&tmp, &view)
    };
    make().map_err(|e| {
        let _ = std::fs::remove_dir_all(&tmp);
        anyhow::anyhow!("cannot make the CPU view of libtorch in {} ({e})", view.display())
    })?;
    Ok(view)
}

/// Fails with advice when the environment's torch is not the expected version
/// (read from its metadata: importing `torch` needs the CUDA packages), and
/// returns the environment's `site-packages`, asked of the same Python.
fn check_version(venv: &python::Venv) -> Result<PathBuf> {
    let out = Command::new(venv.python())
        .args([
            "-c",
            "import importlib.metadata as m, sysconfig\n\
             print(m.version('torch').split('+')[0]); print(sysconfig.get_paths()['purelib'])",
        ])
        .output()
        .context("cannot run the torch environment's python")?;
    let text = String::from_utf8_lossy(&out.stdout);
    let mut lines = text.lines().map(str::trim);
    let version = lines.next().unwrap_or("").to_owned();
    let site = match lines.next() {
        Some(site) if out.status.success() && version == TORCH_VERSION && !site.is_empty() => PathBuf::from(site),
        _ => bail!(
            "the environment {} has torch {version:?}, expected {TORCH_VERSION} ({}); delete that folder and run `cargo xtask setup` again",
            venv.root().display(),
            String::from_utf8_lossy(&out.stderr).trim()
        ),
    };
    let cuda = python::added(venv, "cuda");
    eprintln!(
        "frontier: libtorch {version} from {} ({})",
        venv.root().display(),
        if cuda { "with its CUDA packages" } else { "CPU only; `cargo xtask setup --cuda` adds CUDA" }
    );
    Ok(site)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `site-packages` with a `torch/` holding `libs` and the CUDA backend.
    fn site(libs: &[&str]) -> tempfile::TempDir {
        let site = tempfile::tempdir().unwrap();
        let lib = site.path().join("torch").join("lib");
        std::fs::create_dir_all(&lib).unwrap();
        std::fs::create_dir_all(site.path().join("torch").join("include").join("torch")).unwrap();
        for name in libs.iter().chain(&["libtorch_cuda.so", "libc10_cuda.so"]) {
            std::fs::write(lib.join(name), name).unwrap();
        }
        site
    }

    #[test]
    fn the_view_holds_the_headers_and_the_cpu_libraries_only() {
        let site = site(&VIEW_LIBRARIES);
        let view = make_view(site.path()).unwrap();
        assert_eq!(view, site.path().join(VIEW));
        assert!(view.join("include").join("torch").is_dir());
        assert_eq!(std::fs::read_to_string(view.join("build-version")).unwrap().trim(), TORCH_VERSION);
        let mut names: Vec<String> = std::fs::read_dir(view.join("lib"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        let mut expected = VIEW_LIBRARIES.map(String::from).to_vec();
        expected.sort();
        assert_eq!(names, expected, "no CUDA library in the view");
        // Each is the wheel's own file, through a link relative to the view.
        assert_eq!(std::fs::read_to_string(view.join("lib").join("libtorch_cpu.so")).unwrap(), "libtorch_cpu.so");
        assert!(std::fs::read_link(view.join("lib").join("libc10.so")).unwrap().is_relative());
        // A finished view is kept as it is.
        std::fs::write(view.join("lib").join("mark"), "").unwrap();
        make_view(site.path()).unwrap();
        assert!(view.join("lib").join("mark").is_file());
    }

    #[test]
    fn a_wheel_without_a_library_leaves_no_view_and_names_the_file() {
        let site = site(&["libc10.so", "libtorch.so", "libgomp.so.1", "libshm.so"]);
        let e = format!("{:#}", make_view(site.path()).unwrap_err());
        assert!(e.contains("libtorch_cpu.so") && e.contains("missing"), "{e}");
        let left: Vec<_> = std::fs::read_dir(site.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left, vec![std::ffi::OsString::from("torch")], "no view, whole or partial");
    }
}
