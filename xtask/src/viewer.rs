//! `cargo xtask viewer`: the Rerun viewer that matches the recordings, installed
//! into the per-user cache the first time.

use std::process::Command;

use anyhow::Result;

use crate::{python, run};

/// The Rerun viewer matching the `rerun` crate the recordings are written with.
const RERUN_SDK: &str = "rerun-sdk==0.36.3";

/// The environment with the viewer (`bin/rerun`), installed if needed.
pub fn venv() -> Result<python::Venv> {
    python::ensure("rerun-sdk-0.36.3", &[RERUN_SDK])
}

/// Runs `rerun` with `args` (files, or its own subcommands).
pub fn main(args: &[String]) -> Result<()> {
    let mut cmd = Command::new(venv()?.root().join("bin").join("rerun"));
    cmd.args(args);
    run(cmd)
}
