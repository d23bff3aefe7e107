//! The project's task runner (matklad's cargo-xtask pattern): `cargo xtask <command>`.
//!
//! It only parses commands and runs cargo (and, for benchmarks, the Python peers)
//! with the right arguments, so that every workflow in the README is one command.
//! This file holds the command line, its dispatch and the helpers every command
//! uses; each command is a module of its own (`reproduce`, `viewer`, `example`,
//! `sweep`, `compare`, `test`, `bench`, `results`), as in rust-analyzer's xtask.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};

#[derive(Parser)]
#[command(name = "cargo xtask", about = "frontier's task runner", version)]
struct Cli {
    #[command(subcommand)]
    command: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Install what the learner needs: torch==2.13.0 (libtorch) from PyPI into a
    /// virtual environment in the per-user cache, for the CPU (0.54 GB to download).
    /// Every command that needs it runs this by itself; run it by hand only to
    /// prepare a machine.
    Setup {
        /// Add the CUDA packages (2.2 GB to download), for `--device cuda`.
        #[arg(long)]
        cuda: bool,
    },
    /// Reproduce a scenario of the paper: train both reward designs, evaluate them on
    /// the simulator and the "real" dynamics, write `runs/<scenario>/<reward>/seed-<k>/`
    /// (metrics, trajectories, checkpoints, figures, a Rerun recording).
    /// The arguments go to `frontier-reproduce` (`cargo xtask reproduce --help`).
    /// `reproduce frontier-loop [--task T] …` runs the deploy → collect → retrain
    /// loop instead (`frontier-loop`, `cargo xtask reproduce frontier-loop --help`),
    /// and `reproduce surface [--dim 3|4] …` the scenario beyond the plane
    /// (`frontier-surface`, `cargo xtask reproduce surface --help`).
    #[command(disable_help_flag = true)]
    Reproduce {
        /// `<scenario> [--profile P] [--seeds N] [--first-seed K] [--design D] [--out DIR]
        /// [--device D] [--force] [--spawn | --connect [URL]]`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Check Theorem 1 (claims 1–3) and Corollary 1 of the paper on finished
    /// pure-exploration vector-field runs: long rollouts without resets of each
    /// frozen policy and of a scripted controller that follows the level set.
    /// The arguments go to `frontier-theory` (`cargo xtask theory --help`).
    #[command(disable_help_flag = true)]
    Theory {
        /// `RUN… [--envs N] [--steps T] [--burn-in B] [--out FILE [--force]]`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Open the Rerun viewer (the `rerun` binary of PyPI's `rerun-sdk==0.36.3`,
    /// installed into the per-user cache the first time), for example on a run's
    /// `recording.rrd`. The arguments go to `rerun` (`rerun rrd verify F`, …).
    #[command(disable_help_flag = true)]
    Viewer {
        /// Files or `rerun` arguments.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Print the tables of `docs/results.md` from the runs under `DIR` (their
    /// `summary.json` files): every seed and the mean, both dynamics, deterministic
    /// and sampled actions, and each claim marked met or missed against its
    /// threshold. `--write docs/results.md` regenerates that file's tables instead;
    /// `RUNS --publish SET` copies finished runs into `docs/results/SET/`.
    Results {
        /// Runs as `[<set>/]<scenario>/<design>/seed-<k>/` (a `runs/` folder, or
        /// `docs/results`, which holds the published ones).
        #[arg(default_value = "docs/results")]
        dir: PathBuf,
        /// Rewrite this file's generated blocks (between `<!-- cargo xtask results:
        /// <set>/<scenario> -->` and `<!-- end of generated tables -->`).
        #[arg(long, value_name = "FILE", conflicts_with = "publish")]
        write: Option<PathBuf>,
        /// Copy the finished runs under `DIR` (a `runs/` folder) into
        /// `docs/results/SET/`, keeping their layout and only the files the tables
        /// and the comparison read; unfinished runs are left out and named.
        #[arg(long, value_name = "SET")]
        publish: Option<String>,
        /// With `--publish`: replace seeds the set already has (each only once its
        /// new copy is complete).
        #[arg(long, requires = "publish")]
        force: bool,
    },
    /// Run one of the library crates' examples in release mode, by name (`level_set`,
    /// `field`, `random_policy`, `collect`, `one_step`), installing libtorch first when its
    /// crate links it. The arguments after the name go to the example.
    #[command(disable_help_flag = true)]
    Example {
        /// The example's name, then its arguments.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, required = true)]
        args: Vec<String>,
    },
    /// Run a sweep: a grid of config overlays × reward designs × seeds from a JSON
    /// file (`docs/reproduction.md`, "Sweeps"), one `frontier-reproduce` run per
    /// task, into `<out>/<overlay>/<scenario>/<design>/seed-<k>/`. Prints the plan,
    /// then runs every task that is not done, locally or as a Slurm job array. A
    /// finished task is skipped and an unfinished one resumed, so running a sweep
    /// again is always safe.
    Sweep {
        /// The sweep file.
        file: PathBuf,
        /// Runs at a time on this machine (each on one thread).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
        workers: u16,
        /// Submit the sweep as a Slurm job array (`sbatch --array`) instead of
        /// running it here; the script is written to `<out>/sweep.sbatch`.
        #[arg(long, conflicts_with_all = ["task_id", "plan"])]
        slurm: bool,
        /// Extra `sbatch` arguments for `--slurm` (`--sbatch=--partition=gpu`), repeatable.
        #[arg(long, requires = "slurm", allow_hyphen_values = true, value_name = "ARG")]
        sbatch: Vec<String>,
        /// Run only task `K` (what each Slurm array task does, from
        /// `SLURM_ARRAY_TASK_ID`).
        #[arg(long, value_name = "K", conflicts_with = "plan")]
        task_id: Option<usize>,
        /// Print the plan and where each task stands, and run nothing.
        #[arg(long)]
        plan: bool,
        /// The `frontier-reproduce` binary to run, instead of building it (release).
        #[arg(long, value_name = "PATH")]
        binary: Option<PathBuf>,
        /// The output folder, instead of the file's `out` (default
        /// `runs/sweeps/<file stem>`).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// Compare every design of a scenario with confidence intervals: runs the
    /// grid (the `baselines` profile's designs on seeds 100–109, the vector
    /// field's ablations on seeds 100–104) through `sweep`, here or on Slurm,
    /// resuming what is done, then writes the table of interquartile means with
    /// 95 % stratified bootstrap intervals and three figures (intervals,
    /// learning curves, visitation maps) to `<out>/designs/` and `<out>/ablations/`.
    Compare {
        /// `pure-exploration` or `goal-directed`.
        scenario: String,
        /// Runs at a time on this machine (each on one thread).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
        workers: u16,
        /// Submit the grid as Slurm job arrays instead of running it here.
        #[arg(long, conflicts_with = "read_only")]
        slurm: bool,
        /// Extra `sbatch` arguments for `--slurm`, repeatable.
        #[arg(long, requires = "slurm", allow_hyphen_values = true, value_name = "ARG")]
        sbatch: Vec<String>,
        /// Run nothing: compare the runs the grid holds (unfinished ones are named
        /// and left out).
        #[arg(long)]
        read_only: bool,
        /// Where the comparison goes (default `runs/compare/<scenario>`).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Compare these folders of runs instead of the grid (`DIR` or
        /// `LABEL=DIR`, laid out as `frontier-reproduce` writes them), into
        /// `<out>` itself; runs nothing.
        #[arg(long, num_args = 1.., value_name = "[LABEL=]DIR", conflicts_with_all = ["slurm", "read_only"])]
        runs: Vec<String>,
    },
    /// Run the whole test suite: `cargo fmt --check`, every crate's unit, property,
    /// integration and doc tests, each benchmark once in test mode, the recordings
    /// rendered in the Rerun viewer (skipped, with a message, without a Vulkan
    /// driver), then clippy and rustdoc with warnings denied. With a test filter,
    /// only the tests.
    Test {
        /// Extra arguments passed to `cargo test` (after `--`: a test-name filter, …).
        #[arg(last = true)]
        args: Vec<String>,
    },
    /// Run benchmarks (criterion) and record nothing: the numbers go to the terminal
    /// and `target/criterion/`; `docs/performance.md` says which ones are recorded.
    Bench {
        /// Which benchmark suite to run.
        #[arg(value_enum, default_value_t = Suite::All)]
        suite: Suite,
        /// Extra arguments passed to criterion (after `--`: a filter, `--quick`, …).
        #[arg(last = true)]
        args: Vec<String>,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Suite {
    /// Batched oracle + shaping reward (`crates/shaping/benches/shaping.rs`).
    Shaping,
    /// Box-world steps (`crates/boxworld/benches/step.rs`) and the same step in
    /// numpy (`crates/boxworld/benches/numpy_step.py`), in the same run.
    Boxworld,
    /// SAC updates at batch 256 (`crates/sac-flow/benches/update.rs`) and the same
    /// update in PyTorch (`crates/sac-flow/benches/sac_update.py`), in the same run.
    Sac,
    /// The Python package's batched reward and box-world step
    /// (`python/benches/bench.py`), against the Rust kernels and numpy, in the
    /// same run.
    Python,
    /// Every suite.
    All,
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Task::Setup { cuda } => {
            libtorch::cargo_env()?;
            if cuda {
                libtorch::venv_with_cuda()?;
            }
            Ok(())
        }
        Task::Test { args } => test::main(&args),
        Task::Reproduce { args } => reproduce::main(&args),
        Task::Theory { args } => reproduce::theory(&args),
        Task::Viewer { args } => viewer::main(&args),
        Task::Example { args } => example::main(&args[0], &args[1..]),
        Task::Sweep { file, workers, slurm, sbatch, task_id, plan, binary, out } => {
            sweep::main(&file, out.as_deref(), usize::from(workers), slurm, &sbatch, task_id, plan, binary)
        }
        Task::Compare { scenario, workers, slurm, sbatch, read_only, out, runs } => {
            if runs.is_empty() {
                compare::main(&scenario, usize::from(workers), slurm, &sbatch, read_only, out.as_deref())
            } else {
                compare::folders(&scenario, &runs, out.as_deref())
            }
        }
        Task::Bench { suite, args } => bench::main(suite, &args),
        Task::Results { dir, write, publish: Some(set), force } => {
            debug_assert!(write.is_none(), "clap refuses --write with --publish");
            publish::main(&dir, &set, force)
        }
        Task::Results { dir, write, publish: None, .. } => results::main(&dir, write.as_deref()),
    }
}

/// The workspace root: the parent of this crate's folder.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives one level below the workspace root")
        .to_path_buf()
}

/// A `cargo` command in the workspace root, using the cargo that runs us.
fn cargo() -> Command {
    let mut cmd = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    cmd.current_dir(root());
    cmd
}

/// Runs a command to completion, failing with the command line if it fails.
fn run(mut cmd: Command) -> Result<()> {
    let line = format!("{cmd:?}");
    eprintln!("$ {line}");
    let status = cmd.status().with_context(|| format!("could not start {line}"))?;
    if !status.success() {
        bail!("{line} failed with {status}");
    }
    Ok(())
}

/// A `cargo` command that can build the crates linking libtorch (installing it
/// first when needed).
fn cargo_with_libtorch() -> Result<Command> {
    let mut cmd = cargo();
    cmd.envs(libtorch::cargo_env()?);
    Ok(cmd)
}

/// Cargo's target folder: `CARGO_TARGET_DIR`, or `target/` of the workspace.
fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| root().join("target"), PathBuf::from)
}

/// Where `cargo build --release` puts `frontier-reproduce`.
fn release_binary() -> PathBuf {
    target_dir().join("release").join("frontier-reproduce")
}

/// A JSON file's contents, or an error naming the file (a key named twice in
/// one object is refused: `metrics::files::parse_json`).
fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    metrics::files::parse_json(&text).with_context(|| format!("{} is not valid JSON", path.display()))
}

/// The paths in `dir`, sorted (so that every walk of a folder visits it in one
/// order), or an error naming the folder.
fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read {}", dir.display()))?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()
        .with_context(|| format!("cannot read {}", dir.display()))?;
    entries.sort();
    Ok(entries)
}

mod aggregate;
mod bench;
mod compare;
mod example;
mod libtorch;
mod loop_results;
mod packages;
mod publish;
mod python;
mod reproduce;
mod results;
mod surface_results;
mod sweep;
mod test;
mod viewer;

#[cfg(test)]
mod tidy;
