//! `cargo xtask test`: the whole suite, as CI runs it: formatting, every crate's
//! tests and doc tests, each benchmark once, the examples, the packaging of each
//! library, the sweep (locally and on Slurm), the statistics against `rliable`,
//! the Python package, the recordings in the real viewer, clippy and rustdoc.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::sweep::SLURM_HINT;
use crate::{cargo, cargo_with_libtorch, packages, run, target_dir, viewer};

/// `cargo test` of the whole workspace, as `cargo xtask test` builds it: the
/// examples are run from this build, so both must resolve features alike.
const WORKSPACE_TEST: [&str; 3] = ["test", "--workspace", "--locked"];
/// `cargo xtask test [-- ARGS]`: every stage above, or with `ARGS` only the tests.
pub fn main(args: &[String]) -> Result<()> {
    let before = processes();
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
        // Every x86-64 machine this project runs on has AVX2: the box world's
        // kernel tests fail where its kernel was not compared (a user on a CPU
        // without it sets the variable empty).
        if cfg!(target_arch = "x86_64") && std::env::var_os("FRONTIER_REQUIRE_KERNELS").is_none() {
            cmd.env("FRONTIER_REQUIRE_KERNELS", "avx2");
        }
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
    statistics_tests()?;
    python_tests()?;
    viewer_tests()?;
    // Lints and rustdoc, with every warning an error.
    let mut clippy = cargo_with_libtorch()?;
    clippy.args(["clippy", "--workspace", "--all-targets", "--locked", "--", "-D", "warnings"]);
    run(clippy).context("clippy found warnings (needs the `clippy` component: `rustup component add clippy`)")?;
    let mut doc = cargo_with_libtorch()?;
    doc.args(["doc", "--workspace", "--no-deps", "--locked"]).env("RUSTDOCFLAGS", "-D warnings");
    run(doc).context("rustdoc found warnings")?;
    no_process_left(&before)
}

/// The processes running now, by pid, with their command lines (Linux's `/proc`;
/// empty elsewhere).
fn processes() -> std::collections::BTreeMap<u32, String> {
    let Ok(entries) = std::fs::read_dir("/proc") else { return Default::default() };
    entries
        .filter_map(|e| {
            let e = e.ok()?;
            let pid: u32 = e.file_name().to_str()?.parse().ok()?;
            let cmdline = std::fs::read(e.path().join("cmdline")).ok()?;
            Some((pid, String::from_utf8_lossy(&cmdline).replace('\0', " ").trim().to_string()))
        })
        .filter(|(_, c)| !c.is_empty())
        .collect()
}

/// Fails if a process the suite started is still running: a viewer, one of our
/// binaries, or anything run from the build folder. A test that leaks its child
/// (a viewer it thought it killed, a run it lost track of) shows here. Processes
/// get ten seconds to finish going away.
fn no_process_left(before: &std::collections::BTreeMap<u32, String>) -> Result<()> {
    let ours = |c: &str| {
        c.contains("rerun")
            || c.contains("frontier-reproduce")
            || c.contains("frontier-loop")
            || c.contains("frontier-surface")
            || c.contains(&*target_dir().to_string_lossy())
    };
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    loop {
        let left: Vec<String> = processes()
            .into_iter()
            .filter(|(pid, c)| !before.contains_key(pid) && *pid != std::process::id() && ours(c))
            .map(|(pid, c)| format!("{pid}: {c}"))
            .collect();
        if left.is_empty() {
            return Ok(());
        }
        if std::time::Instant::now() > deadline {
            bail!("the suite left processes running:\n  {}", left.join("\n  "));
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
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
/// The interquartile mean and its bootstrap interval (`metrics::stats`) checked
/// against the `rliable` package, in a pinned environment of the per-user cache
/// (`xtask/src/aggregate.rs`).
fn statistics_tests() -> Result<()> {
    let venv = crate::python::ensure("rliable-1.2.0", &crate::aggregate::RLIABLE)?;
    let mut cmd = cargo_with_libtorch()?;
    cmd.args(["test", "--locked", "--package", "xtask", "--", "--ignored", "aggregate::tests::"])
        .env("FRONTIER_RLIABLE_PYTHON", venv.python());
    run(cmd)
}
/// The Python package `frontier` (`python/`), built into its environment of the
/// per-user cache from this build folder, tested with `pytest` (`python/tests`).
fn python_tests() -> Result<()> {
    let venv = crate::python::package(false)?;
    let mut test = Command::new(venv.python());
    test.args(["-m", "pytest", "-q", "-p", "no:cacheprovider"]).arg(crate::root().join("python").join("tests"));
    run(test).context("the Python package's tests failed")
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
        .env("FRONTIER_RERUN", viewer::venv()?.root().join("bin").join("rerun"));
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
