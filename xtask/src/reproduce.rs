//! `cargo xtask reproduce`: `frontier-reproduce` (or, for `frontier-loop` and
//! `surface`, their own binaries) built in release mode with libtorch set up, run
//! from the user's folder on the repository's configs.

use anyhow::Result;

use crate::{cargo_with_libtorch, root, run, viewer};

/// Runs the scenario (the first of `args`) with the rest of `args`.
pub fn main(args: &[String]) -> Result<()> {
    // Run from the user's folder, so that `--out` is relative to it.
    let mut cmd = cargo_with_libtorch()?;
    cmd.current_dir(std::env::current_dir()?);
    // `frontier-loop` and `surface` have their own binaries; any other scenario is
    // a folder of the profile, for `frontier-reproduce`.
    let (bin, args) = match args.split_first() {
        Some((scenario, rest)) if scenario == "frontier-loop" => ("frontier-loop", rest.to_vec()),
        Some((scenario, rest)) if scenario == "surface" => ("frontier-surface", rest.to_vec()),
        _ => ("frontier-reproduce", args.to_vec()),
    };
    cmd.args(["run", "--release", "--locked", "--package", "experiments", "--bin", bin, "--manifest-path"]);
    cmd.arg(root().join("Cargo.toml")).arg("--").args(&args);
    // The repository's configs, unless the user points at their own.
    if !args.iter().any(|a| a == "--configs" || a.starts_with("--configs=")) {
        cmd.arg("--configs").arg(root().join("configs"));
    }
    if args.iter().any(|a| a == "--spawn") {
        // `--spawn` starts the viewer from PATH: put ours first.
        let bin = viewer::venv()?.root().join("bin");
        let path = std::env::var_os("PATH").unwrap_or_default();
        cmd.env("PATH", std::env::join_paths(std::iter::once(bin).chain(std::env::split_paths(&path)))?);
    }
    run(cmd)
}

/// `cargo xtask theory`: `frontier-theory` built in release mode with libtorch
/// set up, run from the user's folder (so the run folders are relative to it).
pub fn theory(args: &[String]) -> Result<()> {
    let mut cmd = cargo_with_libtorch()?;
    cmd.current_dir(std::env::current_dir()?);
    cmd.args([
        "run",
        "--release",
        "--locked",
        "--package",
        "experiments",
        "--bin",
        "frontier-theory",
        "--manifest-path",
    ]);
    cmd.arg(root().join("Cargo.toml")).arg("--").args(args);
    run(cmd)
}
