//! `cargo xtask bench`: the criterion suites, each with its peer (numpy, PyTorch)
//! run in the same command, and the machine's matrix-product ceiling before,
//! between and after the SAC suite's two halves.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::{Suite, cargo, cargo_with_libtorch, libtorch, python, root, run};

/// The numpy the box-world peer is measured with.
const NUMPY: &str = "numpy==2.4.6";
pub fn main(suite: Suite, args: &[String]) -> Result<()> {
    if suite == Suite::Python {
        return python_suite();
    }
    let mut cmd = if matches!(suite, Suite::Sac | Suite::All) { cargo_with_libtorch()? } else { cargo() };
    cmd.args(["bench", "--locked"]);
    match suite {
        Suite::Shaping => cmd.args(["--package", "frontier-shaping", "--bench", "shaping"]),
        Suite::Boxworld => cmd.args(["--package", "frontier-boxworld", "--bench", "step"]),
        Suite::Sac => cmd.args(["--package", "frontier-sac-flow", "--bench", "update"]),
        Suite::All => cmd.arg("--workspace"),
        Suite::Python => unreachable!("run above"),
    };
    if !args.is_empty() {
        cmd.arg("--").args(args);
    }
    // The SAC peer's environment, and the machine's ceiling before the run.
    let sac_peer = if matches!(suite, Suite::Sac | Suite::All) {
        // `import torch` loads the CUDA libraries, even on the CPU.
        let venv = libtorch::venv_with_cuda()?;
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
    if suite == Suite::All {
        python_suite()?;
    }
    Ok(())
}

/// The batch size the Python suite compares at.
const PYTHON_N: u64 = 65_536;

/// The Python package's reward and step (`python/benches/bench.py`, built in
/// release mode), after the Rust benchmarks of the same work, and the ratios.
fn python_suite() -> Result<()> {
    let started = std::time::SystemTime::now();
    let venv = python::package(true)?;
    let n = PYTHON_N;
    for (package, bench, filter) in [
        ("frontier-shaping", "shaping", format!("^vector_field_fill/vector_field/one_bump/{n}$")),
        // The package's caller is one of its pool's threads: the in-pool step.
        ("frontier-boxworld", "step", format!("^boxworld_step_in_pool/[^/]+/{n}$")),
    ] {
        let mut cmd = cargo();
        cmd.args(["bench", "--locked", "--package", package, "--bench", bench, "--", &filter]);
        run(cmd)?;
    }
    let criterion = crate::target_dir().join("criterion");
    let rust_reward =
        criterion_rate(&criterion.join(format!("vector_field_fill/vector_field_one_bump/{n}")), n, started)?;
    // The step at its fastest kernel (the package steps with the preferred one).
    let mut rust_step = 0.0_f64;
    for kernel in
        std::fs::read_dir(criterion.join("boxworld_step_in_pool")).context("no box-world step was measured")?
    {
        let dir = kernel?.path().join(n.to_string());
        if dir.is_dir() {
            rust_step = rust_step.max(criterion_rate(&dir, n, started)?);
        }
    }
    eprintln!("\nThe same work from Python (the package, in release mode) and in numpy, in one process:");
    let mut peer = Command::new(venv.python());
    peer.arg(root().join("python/benches/bench.py")).arg("--sizes").arg(n.to_string()).env("OMP_NUM_THREADS", "2");
    let rows = output_of(peer)?;
    let rate = |what: &str, implementation: &str| -> Result<f64> {
        rows.lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .find(|v| v["what"] == what && v["impl"] == implementation)
            .and_then(|v| v["per_s"].as_f64())
            .with_context(|| format!("python/benches/bench.py printed no {what} rate of {implementation}"))
    };
    let (py_reward, np_reward) = (rate("reward", "frontier")?, rate("reward", "numpy")?);
    let (py_step, np_step) = (rate("step", "frontier")?, rate("step", "numpy")?);
    let m = |x: f64| x / 1e6;
    eprintln!(
        "\nN = {n}, M items/s:\n  reward: Rust kernel {:.1}, from Python {:.1} ({:.2}x the kernel's time), numpy {:.1} \
         (Python {:.1}x numpy)\n  step:   Rust kernel {:.1}, from Python {:.1} ({:.2}x the kernel's time), numpy {:.1} \
         (Python {:.1}x numpy)",
        m(rust_reward),
        m(py_reward),
        rust_reward / py_reward,
        m(np_reward),
        py_reward / np_reward,
        m(rust_step),
        m(py_step),
        rust_step / py_step,
        m(np_step),
        py_step / np_step,
    );
    Ok(())
}

/// Items per second of a criterion benchmark of `n` items measured in this run
/// (its estimates written after `since`; an older file means the filter missed).
fn criterion_rate(dir: &std::path::Path, n: u64, since: std::time::SystemTime) -> Result<f64> {
    let file = dir.join("new").join("estimates.json");
    let fresh = std::fs::metadata(&file).and_then(|m| m.modified()).is_ok_and(|t| t >= since);
    if !fresh {
        bail!("{} was not written by this run: the benchmark's filter matched nothing", file.display());
    }
    let v = crate::read_json(&file)?;
    let ns = v["mean"]["point_estimate"].as_f64().with_context(|| format!("{} has no mean", file.display()))?;
    Ok(n as f64 / (ns * 1e-9))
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
