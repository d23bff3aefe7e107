//! The project's task runner (matklad's cargo-xtask pattern): `cargo xtask <command>`.
//!
//! It only parses commands and runs cargo (and, for benchmarks, the Python peers)
//! with the right arguments, so that every workflow in the README is one command.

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
    /// virtual environment in the per-user cache. Every command that needs it runs
    /// this by itself; run it by hand only to prepare a machine.
    Setup,
    /// Reproduce a scenario of the paper: train both reward designs, evaluate them on
    /// the simulator and the "real" dynamics, write `runs/<scenario>/<reward>/seed-<k>/`
    /// (metrics, trajectories, checkpoints, figures, a Rerun recording).
    /// The arguments go to `frontier-reproduce` (`cargo xtask reproduce --help`).
    /// `reproduce frontier-loop [--task T] …` runs the deploy → collect → retrain
    /// loop instead (`frontier-loop`, `cargo xtask reproduce frontier-loop --help`).
    #[command(disable_help_flag = true)]
    Reproduce {
        /// `<scenario> [--profile P] [--seeds N] [--first-seed K] [--design D] [--out DIR]
        /// [--device D] [--force] [--spawn | --connect [URL]]`.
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
    /// threshold. `--write docs/results.md` regenerates that file's tables instead.
    Results {
        /// Runs as `[<set>/]<scenario>/<design>/seed-<k>/` (a `runs/` folder, or
        /// `docs/results`, which holds the published ones).
        #[arg(default_value = "docs/results")]
        dir: PathBuf,
        /// Rewrite this file's generated blocks (between `<!-- cargo xtask results:
        /// <set>/<scenario> -->` and `<!-- end of generated tables -->`).
        #[arg(long, value_name = "FILE")]
        write: Option<PathBuf>,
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
    /// Every suite.
    All,
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Task::Setup => libtorch::cargo_env().map(drop),
        Task::Test { args } => test(&args),
        Task::Reproduce { args } => {
            // Run from the user's folder, so that `--out` is relative to it.
            let mut cmd = cargo_with_libtorch()?;
            cmd.current_dir(std::env::current_dir()?);
            // `frontier-loop` is the loop's own binary; any other scenario is a folder
            // of the profile, for `frontier-reproduce`.
            let (bin, args) = match args.split_first() {
                Some((scenario, rest)) if scenario == "frontier-loop" => ("frontier-loop", rest.to_vec()),
                _ => ("frontier-reproduce", args.clone()),
            };
            cmd.args(["run", "--release", "--locked", "--package", "experiments", "--bin", bin, "--manifest-path"]);
            cmd.arg(root().join("Cargo.toml")).arg("--").args(&args);
            // The repository's configs, unless the user points at their own.
            if !args.iter().any(|a| a == "--configs" || a.starts_with("--configs=")) {
                cmd.arg("--configs").arg(root().join("configs"));
            }
            if args.iter().any(|a| a == "--spawn") {
                // `--spawn` starts the viewer from PATH: put ours first.
                let bin = viewer_venv()?.root().join("bin");
                let path = std::env::var_os("PATH").unwrap_or_default();
                cmd.env("PATH", std::env::join_paths(std::iter::once(bin).chain(std::env::split_paths(&path)))?);
            }
            run(cmd)
        }
        Task::Viewer { args } => {
            let mut cmd = Command::new(viewer_venv()?.root().join("bin").join("rerun"));
            cmd.args(&args);
            run(cmd)
        }
        Task::Example { args } => example(&args[0], &args[1..]),
        Task::Sweep { file, workers, slurm, sbatch, task_id, plan, binary, out } => {
            sweep(&file, out.as_deref(), usize::from(workers), slurm, &sbatch, task_id, plan, binary)
        }
        Task::Bench { suite, args } => bench(suite, &args),
        Task::Results { dir, write } => results::main(&dir, write.as_deref()),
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

/// `cargo test` of the whole workspace, as `cargo xtask test` builds it: the
/// examples are run from this build, so both must resolve features alike.
const WORKSPACE_TEST: [&str; 3] = ["test", "--workspace", "--locked"];

fn test(args: &[String]) -> Result<()> {
    // The style guide first, since it fails in seconds: the formatting of
    // `rustfmt.toml`.
    let mut fmt = cargo();
    fmt.args(["fmt", "--all", "--check"]);
    run(fmt).context("`cargo fmt --check` found unformatted code: run `cargo fmt --all` (needs the `rustfmt` component: `rustup component add rustfmt`)")?;
    // Libraries, binaries, integration tests and doc tests, then each benchmark once
    // in test mode. (`--all-targets` would resolve features differently from the
    // doc-test build and rebuild tch between the two, ≈ 2 minutes each time.)
    for targets in [&[][..], &["--bench", "*"][..]] {
        let mut cmd = cargo_with_libtorch()?;
        cmd.args(WORKSPACE_TEST).args(targets);
        if !args.is_empty() {
            cmd.arg("--").args(args);
        }
        run(cmd)?;
    }
    if !args.is_empty() {
        // A filtered run is for one test, not for the style gate.
        return Ok(());
    }
    let packages = packages::workspace()?;
    examples(&packages)?;
    package_libraries(&packages)?;
    sweep_tests()?;
    viewer_tests()?;
    // Lints and rustdoc, with every warning an error.
    let mut clippy = cargo_with_libtorch()?;
    clippy.args(["clippy", "--workspace", "--all-targets", "--locked", "--", "-D", "warnings"]);
    run(clippy).context("clippy found warnings (needs the `clippy` component: `rustup component add clippy`)")?;
    let mut doc = cargo_with_libtorch()?;
    doc.args(["doc", "--workspace", "--no-deps", "--locked"]).env("RUSTDOCFLAGS", "-D warnings");
    run(doc).context("rustdoc found warnings")?;
    Ok(())
}

/// Runs every example of the workspace with no arguments, in an empty temporary
/// folder (for those that write a file): each is quick by design and fails on a
/// wrong result or a bad argument. It runs the binaries `cargo test --workspace`
/// built, as cargo reports them: `cargo run --package` would resolve features for
/// that one package and rebuild the dependencies whose features differ (tch
/// among them), minutes on a fresh machine.
fn examples(packages: &[packages::Package]) -> Result<()> {
    let mut built = cargo_with_libtorch()?;
    built.args(WORKSPACE_TEST).args(["--no-run", "--message-format=json"]);
    built.stderr(std::process::Stdio::inherit());
    let out = built.output().context("could not start `cargo test --no-run` to find the examples")?;
    if !out.status.success() {
        bail!("`cargo test --workspace --no-run` failed with {}", out.status);
    }
    let mut binaries = std::collections::HashMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let Ok(message) = serde_json::from_str::<serde_json::Value>(line) else { continue };
        let target = &message["target"];
        let is_example = target["kind"].as_array().is_some_and(|k| k.iter().any(|k| k == "example"));
        if let (true, Some(name), Some(exe)) = (is_example, target["name"].as_str(), message["executable"].as_str())
            && binaries.insert(name.to_owned(), PathBuf::from(exe)).is_some_and(|other| other != Path::new(exe))
        {
            bail!("two packages have an example called `{name}`; `cargo xtask test` runs examples by name");
        }
    }
    let here = tempfile::tempdir()?;
    for p in packages {
        for example in &p.examples {
            let Some(binary) = binaries.get(example) else {
                bail!("`cargo test --workspace` built no binary for the example `{example}` of {}", p.name);
            };
            let mut cmd = Command::new(binary);
            cmd.current_dir(here.path());
            run(cmd).with_context(|| format!("the example `{example}` of {} failed", p.name))?;
        }
    }
    Ok(())
}

/// `cargo xtask sweep`: see [`Task::Sweep`].
#[allow(clippy::too_many_arguments)]
fn sweep(
    file: &Path,
    out: Option<&Path>,
    workers: usize,
    slurm: bool,
    sbatch: &[String],
    task_id: Option<usize>,
    plan: bool,
    binary: Option<PathBuf>,
) -> Result<()> {
    let sweep = sweep::Sweep::load(file, &root().join("configs"), out)?;
    if let Some(id) = task_id {
        // One array task: the binary was built (or named) by whoever submitted it.
        let binary = binary.unwrap_or_else(release_binary);
        sweep.write_configs()?;
        let state = sweep.run_task(id, &binary)?;
        let dir = sweep.run_dir(&sweep.tasks[id]);
        match state {
            sweep::State::Done => println!("task {id}: already done ({}), skipped", dir.display()),
            _ => println!("task {id}: done ({})", dir.display()),
        }
        return Ok(());
    }
    sweep.print_plan();
    if plan {
        return Ok(());
    }
    // Refused before the build, not after it.
    if slurm && !sweep::runs("sbatch") {
        bail!("--slurm: `sbatch` cannot run on this machine; it needs a Slurm client ({SLURM_HINT})");
    }
    let binary = match binary {
        Some(b) => b,
        None => {
            let mut build = cargo_with_libtorch()?;
            build.args(["build", "--release", "--locked", "--package", "experiments", "--bin", "frontier-reproduce"]);
            run(build)?;
            release_binary()
        }
    };
    let binary = std::path::absolute(&binary)?;
    sweep.write_configs()?;
    if !slurm {
        return sweep.run_local(workers, &binary);
    }
    let script = sweep.write_sbatch(&std::env::current_exe()?, &binary)?;
    let out = Command::new("sbatch").arg("--parsable").args(sbatch).arg(&script).output().map_err(|e| {
        anyhow::anyhow!("cannot run `sbatch` ({e}): --slurm needs a Slurm client on this machine ({SLURM_HINT})")
    })?;
    if !out.status.success() {
        bail!("`sbatch {}` failed: {}", script.display(), String::from_utf8_lossy(&out.stderr).trim());
    }
    let job = String::from_utf8_lossy(&out.stdout).trim().to_owned();
    println!(
        "submitted job array {job} ({} tasks, script {}): `squeue -j {job}` shows it, `cargo xtask sweep {} --out {} --plan` what is done",
        sweep.tasks.len(),
        script.display(),
        file.display(),
        sweep.out.display()
    );
    Ok(())
}

/// How to get a Slurm to try the sweep on.
const SLURM_HINT: &str =
    "for a one-node cluster on this machine, run `.ci/slurm-up` as root (Debian's slurmctld, slurmd and munge)";

/// Cargo's target folder: `CARGO_TARGET_DIR`, or `target/` of the workspace.
fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| root().join("target"), PathBuf::from)
}

/// Where `cargo build --release` puts `frontier-reproduce`.
fn release_binary() -> PathBuf {
    target_dir().join("release").join("frontier-reproduce")
}

/// Writes `bytes` to a temporary file beside `path` and renames it over `path`,
/// so `path` is always either its old contents or all of the new. A file that
/// existed keeps its mode (a temporary file is private to its owner).
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let mut tmp = tempfile::NamedTempFile::new_in(parent)?;
    std::io::Write::write_all(&mut tmp, bytes)?;
    if let Ok(meta) = std::fs::metadata(path) {
        std::fs::set_permissions(tmp.path(), meta.permissions())?;
    }
    tmp.persist(path).with_context(|| format!("cannot replace {}", path.display()))?;
    Ok(())
}

/// `cargo run --release` of the example `name`, from whichever package has it.
fn example(name: &str, args: &[String]) -> Result<()> {
    let packages = packages::workspace()?;
    let Some(p) = packages.iter().find(|p| p.examples.iter().any(|e| e == name)) else {
        let known: Vec<&str> = packages.iter().flat_map(|p| p.examples.iter().map(String::as_str)).collect();
        bail!("no example is called {name:?}; the examples are: {}", known.join(", "));
    };
    let mut cmd = if p.links_libtorch { cargo_with_libtorch()? } else { cargo() };
    cmd.args(["run", "--release", "--locked", "--package", &p.name, "--example", name, "--"]).args(args);
    run(cmd)
}

/// `cargo package` for every publishable crate at once (cargo resolves their
/// dependencies on each other against the packages it just made), verified: each
/// builds from the files of its own `.crate` alone. And the minimum Rust version
/// they promise, against the toolchain this run tests.
fn package_libraries(packages: &[packages::Package]) -> Result<()> {
    let libraries: Vec<&packages::Package> = packages.iter().filter(|p| p.publishable).collect();
    let mut cmd = cargo_with_libtorch()?;
    // `--allow-dirty`: this checks what would be published from the working tree,
    // committed or not.
    cmd.args(["package", "--locked", "--allow-dirty"]);
    // Cargo takes a registry package of a given version to be immutable: it reuses
    // the sources it extracted and the build it made of it in an earlier run. The
    // crates packaged here keep their version while their code changes, so each run
    // packages and verifies them in a target folder of its own (a new path, so a
    // new local registry too), removed afterwards.
    std::fs::create_dir_all(target_dir())?;
    let verify = tempfile::Builder::new().prefix("package-verify-").tempdir_in(target_dir())?;
    cmd.env("CARGO_TARGET_DIR", verify.path());
    for p in &libraries {
        cmd.args(["--package", &p.name]);
    }
    run(cmd).context("a library crate does not build from its own package")?;
    let rustc = packages::rustc_version()?;
    for p in &libraries {
        let Some(msrv) = &p.rust_version else { bail!("{} states no `rust-version`", p.name) };
        if packages::is_release(&rustc, msrv) {
            eprintln!("{}: rust-version {msrv}, tested by this run (rustc {rustc})", p.name);
        } else {
            eprintln!("{}: rust-version {msrv}, NOT tested by this run (rustc {rustc}; CI uses {msrv})", p.name);
        }
    }
    Ok(())
}

/// The sweep run end to end (`xtask/src/sweep.rs`): locally always, and as a real
/// Slurm job array when a Slurm controller answers; skipped with a message that
/// says how to start one otherwise, or refused when `FRONTIER_REQUIRE_SLURM=1` (as
/// in CI). Uses the binaries the tests above built.
fn sweep_tests() -> Result<()> {
    let slurm = Command::new("sinfo").arg("-h").output().is_ok_and(|o| o.status.success());
    let filter = if slurm {
        "sweep::tests::a_"
    } else {
        let hint = format!("no Slurm controller answers `sinfo`, so the sweep's Slurm test cannot run; {SLURM_HINT}");
        if std::env::var_os("FRONTIER_REQUIRE_SLURM").is_some_and(|v| v == "1") {
            bail!("FRONTIER_REQUIRE_SLURM=1: {hint}");
        }
        eprintln!("\nSKIPPED the sweep's Slurm test (xtask/src/sweep.rs): {hint}\n");
        "sweep::tests::a_local_sweep"
    };
    let mut cmd = cargo_with_libtorch()?;
    cmd.args(["test", "--locked", "--package", "xtask", "--", "--ignored", filter])
        .env("FRONTIER_XTASK", std::env::current_exe()?)
        .env("FRONTIER_REPRODUCE", target_dir().join("debug").join("frontier-reproduce"));
    run(cmd)
}

/// Debian's package of the software Vulkan renderer (llvmpipe) the viewer tests
/// need on a machine without a GPU.
const SOFTWARE_VULKAN: &str = "mesa-vulkan-drivers";

/// The recordings rendered by the real viewer, headless
/// (`crates/experiments/tests/viewer.rs`): run when a Vulkan driver is installed,
/// otherwise skipped with a message that says how to install one, or refused
/// when `FRONTIER_REQUIRE_VIEWER=1` (as in CI).
fn viewer_tests() -> Result<()> {
    if vulkan_drivers().is_empty() {
        let hint = format!(
            "no Vulkan driver is installed, so the viewer tests cannot render; install Debian's software renderer with \
             `apt-get install -y {SOFTWARE_VULKAN}` and run `cargo xtask test` again"
        );
        if std::env::var_os("FRONTIER_REQUIRE_VIEWER").is_some_and(|v| v == "1") {
            bail!("FRONTIER_REQUIRE_VIEWER=1: {hint}");
        }
        eprintln!("\nSKIPPED the viewer tests (crates/experiments/tests/viewer.rs): {hint}\n");
        return Ok(());
    }
    let mut cmd = cargo_with_libtorch()?;
    cmd.args(["test", "--workspace", "--locked", "--test", "viewer", "--", "--ignored"])
        .env("FRONTIER_RERUN", viewer_venv()?.root().join("bin").join("rerun"));
    run(cmd)
}

/// The Vulkan driver manifests (ICDs) the loader would find.
fn vulkan_drivers() -> Vec<PathBuf> {
    let listed = ["VK_DRIVER_FILES", "VK_ICD_FILENAMES"]
        .iter()
        .filter_map(std::env::var_os)
        .flat_map(|v| std::env::split_paths(&v).collect::<Vec<_>>());
    let standard = ["/usr/share/vulkan/icd.d", "/usr/local/share/vulkan/icd.d", "/etc/vulkan/icd.d"]
        .iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"));
    listed.chain(standard).filter(|p| p.is_file()).collect()
}

/// The Rerun viewer matching the `rerun` crate the recordings are written with.
const RERUN_SDK: &str = "rerun-sdk==0.36.3";

fn viewer_venv() -> Result<python::Venv> {
    python::ensure("rerun-sdk-0.36.3", &[RERUN_SDK])
}

/// The numpy the box-world peer is measured with.
const NUMPY: &str = "numpy==2.4.6";

fn bench(suite: Suite, args: &[String]) -> Result<()> {
    let mut cmd = if matches!(suite, Suite::Sac | Suite::All) { cargo_with_libtorch()? } else { cargo() };
    cmd.args(["bench", "--locked"]);
    match suite {
        Suite::Shaping => cmd.args(["--package", "frontier-shaping", "--bench", "shaping"]),
        Suite::Boxworld => cmd.args(["--package", "frontier-boxworld", "--bench", "step"]),
        Suite::Sac => cmd.args(["--package", "frontier-sac-flow", "--bench", "update"]),
        Suite::All => cmd.arg("--workspace"),
    };
    if !args.is_empty() {
        cmd.arg("--").args(args);
    }
    // The SAC peer's environment, and the machine's ceiling before the run.
    let sac_peer = if matches!(suite, Suite::Sac | Suite::All) {
        let venv = libtorch::venv()?;
        let before = gemm_ceiling(&venv)?;
        Some((venv, before))
    } else {
        None
    };
    run(cmd)?;
    if matches!(suite, Suite::Boxworld | Suite::All) {
        let venv = python::ensure("bench-numpy", &[NUMPY])?;
        eprintln!("\nThe same step in vectorized numpy ({NUMPY}), for comparison:");
        let mut peer = Command::new(venv.python());
        peer.arg(root().join("crates/boxworld/benches/numpy_step.py")).env("OMP_NUM_THREADS", "2");
        run(peer)?;
    }
    if let Some((venv, before)) = &sac_peer {
        eprintln!(
            "\nThe same update in PyTorch {} (eager, 2 threads, flushed denormals), for comparison:",
            libtorch::TORCH_VERSION
        );
        let mut peer = Command::new(venv.python());
        peer.arg(sac_peer_script());
        let between = ceiling_of(&output_of(peer)?)?;
        let after = gemm_ceiling(venv)?;
        eprintln!("\n{}", ceiling_drift(&[*before, between, after]));
    }
    Ok(())
}

/// Runs a command to completion, its standard output shown as it is and
/// returned, failing with the command line if it fails.
fn output_of(mut cmd: Command) -> Result<String> {
    let line = format!("{cmd:?}");
    eprintln!("$ {line}");
    let out = cmd.stderr(std::process::Stdio::inherit()).output().with_context(|| format!("could not start {line}"))?;
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    print!("{text}");
    if !out.status.success() {
        bail!("{line} failed with {}", out.status);
    }
    Ok(text)
}

/// The PyTorch peer of the SAC benchmark.
fn sac_peer_script() -> PathBuf {
    root().join("crates/sac-flow/benches/sac_update.py")
}

/// The machine's `2048³` matrix-product rate in GFLOP/s, measured by the SAC
/// peer script (`--ceiling-only`).
fn gemm_ceiling(venv: &python::Venv) -> Result<f64> {
    let mut cmd = Command::new(venv.python());
    cmd.arg(sac_peer_script()).args(["--ceiling-only", "--seconds", "3"]);
    ceiling_of(&output_of(cmd)?)
}

/// The `gemm_2048_gflops` of the first line the SAC peer script printed.
fn ceiling_of(text: &str) -> Result<f64> {
    let first = text.lines().next().unwrap_or_default();
    let value: serde_json::Value = serde_json::from_str(first)
        .with_context(|| format!("the SAC peer printed {first:?} first, not a JSON object"))?;
    value["gemm_2048_gflops"]
        .as_f64()
        .with_context(|| format!("the SAC peer's first line has no `gemm_2048_gflops`: {first:?}"))
}

/// What the ceiling measured before the run, between its two halves (ours, then
/// the peer's) and after it says about the host's speed: the run's ratios
/// compare measurements taken minutes apart, so a host that changed speed
/// moves them.
fn ceiling_drift(readings: &[f64]) -> String {
    let shown: Vec<String> = readings.iter().map(|r| format!("{r:.0}")).collect();
    let (low, high) = readings.iter().fold((f64::INFINITY, 0.0_f64), |(l, h), &r| (l.min(r), h.max(r)));
    let spread = (high / low - 1.0) * 100.0;
    let head = format!(
        "The machine's ceiling (a 2048³ float32 matrix product on 2 threads), before this run, between its \
         two halves and after it: {} GFLOP/s (the highest {spread:.0} % above the lowest).",
        shown.join(", ")
    );
    if spread > 10.0 {
        format!(
            "{head} The host's speed moved by more than 10 % during the run, so its ratios against the \
             peer are not to be trusted: run it again."
        )
    } else {
        head
    }
}

mod libtorch;
mod loop_results;
mod packages;
mod python;
mod results;
mod sweep;

#[cfg(test)]
mod tidy;

#[cfg(test)]
mod tests {
    use super::ceiling_drift;

    #[test]
    fn a_ceiling_that_moved_more_than_a_tenth_says_the_ratios_are_not_to_be_trusted() {
        let steady = ceiling_drift(&[180.0, 171.0, 175.0]);
        assert!(steady.contains("180, 171, 175 GFLOP/s") && steady.contains("5 % above"), "{steady}");
        assert!(!steady.contains("not to be trusted"), "{steady}");
        for readings in [[94.0, 148.0, 95.0], [100.0, 100.0, 115.0]] {
            let moved = ceiling_drift(&readings);
            assert!(moved.contains("not to be trusted"), "{moved}");
        }
    }

    #[test]
    fn the_ceiling_is_read_from_the_peers_first_line_or_the_error_says_what_came() {
        let text = "{\"gemm_2048_gflops\": 147.5, \"threads\": 2}\n{\"actor\": \"gaussian\"}\n";
        assert_eq!(super::ceiling_of(text).unwrap(), 147.5);
        let err = super::ceiling_of("Traceback (most recent call last)\n").unwrap_err().to_string();
        assert!(err.contains("Traceback"), "{err}");
        let err = super::ceiling_of("{\"threads\": 2}\n").unwrap_err().to_string();
        assert!(err.contains("gemm_2048_gflops"), "{err}");
    }
}
