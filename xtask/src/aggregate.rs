//! Aggregates over seeds for `cargo xtask results`: the interquartile mean with
//! its 95 % stratified bootstrap interval (`metrics::stats`), with the settings
//! every table uses, and the check of that code against the `rliable` package
//! that introduced the method (run by `cargo xtask test`).

/// The Python environment the check runs `rliable` in: versions that import
/// together (`pandas` 3 breaks `arch` 7.2 at import; `arch` 8 changed the
/// bootstrap's keyword arguments; older `arch` wheels fail against `numpy` 2).
pub const RLIABLE: [&str; 5] = ["rliable==1.2.0", "arch==7.2.0", "pandas==2.3.3", "numpy==2.4.6", "scipy==1.17.1"];

/// The IQM of one design's seeds with its interval.
pub fn iqm_interval(scores: &[f64]) -> anyhow::Result<metrics::stats::Interval> {
    Ok(metrics::stats::iqm_interval(scores)?)
}

#[cfg(test)]
mod tests {
    use std::process::Command;

    use metrics::stats::{CONFIDENCE, REPS, SEED};

    /// `rliable`'s IQM and interval of `scores[task][run]` (it takes runs × tasks).
    const RLIABLE_SCRIPT: &str = r#"
import json, sys, warnings
warnings.simplefilter("ignore")
import numpy as np
from rliable import library as rly, metrics
scores = np.array(json.loads(sys.argv[1]))
# rliable's stratified bootstrap draws from NumPy's global stream (its
# `random_state` reaches arch, not the draws): seeded here, its answer is fixed.
np.random.seed(0)
est, ci = rly.get_interval_estimates(
    {"x": scores.T}, lambda s: np.array([metrics.aggregate_iqm(s)]),
    reps=int(sys.argv[2]), confidence_interval_size=float(sys.argv[3]),
    random_state=np.random.RandomState(0))
print(json.dumps([float(est["x"][0]), float(ci["x"][0][0]), float(ci["x"][1][0])]))
"#;

    #[test]
    #[ignore = "needs rliable in a Python environment: run by `cargo xtask test`"]
    fn the_iqm_and_its_interval_agree_with_rliable_to_a_step_of_the_bootstrap_lattice() {
        let python =
            std::env::var("FRONTIER_RLIABLE_PYTHON").expect("FRONTIER_RLIABLE_PYTHON is set by `cargo xtask test`");
        // Shapes and spreads like a results table: one scenario (a task) of ten
        // seeds with one failed seed; two tasks of unequal spread; one of five.
        // With each its lattice: a replicate's IQM is a mean of `m` kept scores
        // that are multiples of the scores' last decimal, so it is a multiple
        // of that decimal over `m` (ten scores keep six, twenty keep ten, five
        // keep three).
        let cases: [(Vec<Vec<f64>>, f64); 3] = [
            (vec![vec![0.91, 0.88, 0.95, 0.12, 0.90, 0.93, 0.89, 0.94, 0.83, 0.97]], 0.01 / 6.0),
            (
                vec![
                    vec![0.91, 0.88, 0.95, 0.12, 0.90, 0.93, 0.89, 0.94, 0.83, 0.97],
                    vec![0.41, 0.52, 0.33, 0.47, 0.60, 0.38, 0.55, 0.44, 0.29, 0.50],
                ],
                0.01 / 10.0,
            ),
            (vec![vec![0.021, 0.034, 0.027, 0.064, 0.018]], 0.001 / 3.0),
        ];
        for (scores, lattice) in &cases {
            let out = Command::new(&python)
                .args(["-c", RLIABLE_SCRIPT, &serde_json::to_string(scores).unwrap(), &REPS.to_string()])
                .arg(CONFIDENCE.to_string())
                .output()
                .expect("the rliable environment's python runs");
            assert!(out.status.success(), "rliable: {}", String::from_utf8_lossy(&out.stderr));
            let theirs: [f64; 3] = serde_json::from_slice(&out.stdout).unwrap();
            let ours =
                metrics::stats::stratified_bootstrap(scores, metrics::stats::iqm, REPS, CONFIDENCE, SEED).unwrap();
            // The point estimate is the same computation. The interval's ends are
            // quantiles of the replicates, estimated from two random streams: with
            // 50 000 replicates each lands on the true quantile's lattice point or
            // the next one, so they agree to within one step of the lattice.
            assert!((ours.estimate - theirs[0]).abs() < 1e-12, "IQM of {scores:?}: ours {ours:?}, rliable {theirs:?}");
            for (name, a, b) in [("lower", ours.lo, theirs[1]), ("upper", ours.hi, theirs[2])] {
                assert!(
                    (a - b).abs() <= lattice + 1e-9,
                    "{name} end for {scores:?}: ours {ours:?}, rliable {theirs:?}, more than one lattice step {lattice} apart"
                );
            }
            eprintln!("{scores:?}: ours {ours:?}, rliable {theirs:?}");
        }
    }
}
