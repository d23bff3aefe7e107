//! `cargo xtask compare <scenario>`: the comparison grid of a scenario — every
//! design of the `baselines` profile on seeds 100–109
//! (`configs/sweeps/compare-<scenario>.json`) and the vector field's ablations
//! on seeds 100–104 (`configs/sweeps/ablations-<scenario>.json`), none of them
//! seeds any setting was chosen on — run through `cargo xtask sweep` (here or
//! on Slurm, resuming what is done), then compared by `frontier-compare`: the
//! table of interquartile means with their 95 % bootstrap intervals and the
//! figures, in `<out>/designs/` and `<out>/ablations/`. With `--runs`, it
//! compares the given folders of runs instead, and runs nothing.

use std::path::{Path, PathBuf};

use anyhow::Result;

use crate::sweep::Sweep;
use crate::{cargo_with_libtorch, root, run, target_dir};

/// Refuses a name that is not a scenario's, naming the argument.
fn check_scenario(scenario: &str) -> Result<()> {
    scenario.parse::<metrics::Scenario>().map(drop).map_err(|e| anyhow::anyhow!("scenario: {e}"))
}

/// The grid's sweep files of `scenario`: the designs, then the ablations.
pub fn grid(scenario: &str) -> [PathBuf; 2] {
    let sweeps = root().join("configs").join("sweeps");
    [sweeps.join(format!("compare-{scenario}.json")), sweeps.join(format!("ablations-{scenario}.json"))]
}

/// Runs (unless `read_only`) and compares the grid of `scenario` into `out`.
pub fn main(
    scenario: &str,
    workers: usize,
    slurm: bool,
    sbatch: &[String],
    read_only: bool,
    out: Option<&Path>,
) -> Result<()> {
    check_scenario(scenario)?;
    let out =
        std::path::absolute(out.map_or_else(|| Path::new("runs").join("compare").join(scenario), Path::to_path_buf))?;
    let files = grid(scenario);
    // Both sweeps are checked before either runs.
    let sweeps = files.iter().map(|f| Sweep::load(f, &root().join("configs"), None)).collect::<Result<Vec<_>>>()?;
    if !read_only {
        for file in &files {
            crate::sweep::main(file, None, workers, slurm, sbatch, None, false, None)?;
        }
        if slurm {
            println!(
                "Submitted. Once the jobs have finished, `cargo xtask compare {scenario} --read-only` writes the comparison."
            );
            return Ok(());
        }
    }
    let binary = build()?;
    let [designs, ablations] = [&sweeps[0], &sweeps[1]];
    let mut cmd = std::process::Command::new(&binary);
    cmd.arg(scenario).args(designs.overlay_dirs()).arg("--out").arg(out.join("designs"));
    run(cmd)?;
    let mut cmd = std::process::Command::new(&binary);
    cmd.arg(scenario);
    for (name, dir) in ablations.overlay_names().iter().zip(ablations.overlay_dirs()) {
        cmd.arg(format!("{name}={}", dir.display()));
    }
    cmd.arg("--out").arg(out.join("ablations"));
    run(cmd)
}

/// `frontier-compare`, built in release mode with libtorch set up.
fn build() -> Result<PathBuf> {
    let mut build = cargo_with_libtorch()?;
    build.args(["build", "--release", "--locked", "--package", "experiments", "--bin", "frontier-compare"]);
    run(build)?;
    Ok(target_dir().join("release").join("frontier-compare"))
}

/// Compares the folders of runs `runs` (`DIR` or `LABEL=DIR`) of `scenario`
/// into `out` (default `runs/compare/<scenario>/folders`), running nothing.
pub fn folders(scenario: &str, runs: &[String], out: Option<&Path>) -> Result<()> {
    check_scenario(scenario)?;
    let out = out.map_or_else(|| Path::new("runs").join("compare").join(scenario).join("folders"), Path::to_path_buf);
    let mut cmd = std::process::Command::new(build()?);
    // From the user's folder, so that relative folders are theirs.
    cmd.current_dir(std::env::current_dir()?).arg(scenario).args(runs).arg("--out").arg(out);
    run(cmd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_scenario_is_refused_naming_the_argument() {
        let out = tempfile::tempdir().unwrap();
        let e = format!("{:#}", main("pure-exploraton", 1, false, &[], true, Some(out.path())).unwrap_err());
        assert!(e.contains("scenario") && e.contains("pure-exploraton"), "{e}");
        let e = format!("{:#}", folders("goal-direct", &["runs".into()], Some(out.path())).unwrap_err());
        assert!(e.contains("scenario") && e.contains("goal-direct"), "{e}");
    }

    #[test]
    fn every_scenario_has_its_grid_of_designs_and_ablations_on_unseen_seeds() {
        for scenario in metrics::Scenario::ALL.map(metrics::Scenario::name) {
            for (file, seeds) in grid(scenario).iter().zip([100..110, 100..105]) {
                let sweep = Sweep::load(file, &root().join("configs"), None).unwrap();
                let mut used: Vec<u64> = sweep.tasks.iter().flat_map(|t| t.seed..t.seed + t.seeds).collect();
                used.sort_unstable();
                used.dedup();
                assert_eq!(used, seeds.collect::<Vec<_>>(), "{}", file.display());
            }
        }
    }
}
