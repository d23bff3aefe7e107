//! The tables of the surface scenario (`frontier-surface`) in `docs/results.md`:
//! one row per design, plane schedule and seed, and the scenario's targets
//! counted over seeds, from the runs' `summary.json` (`metrics::SurfaceRunSummary`).
//!
//! Runs are `[<set>/]surface-<d>d/<design>/seed-<k>/summary.json`; a block
//! `<!-- cargo xtask results: [<set>/]surface-<d>d -->` holds their tables.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use metrics::surface::{self, SurfaceRunSummary};

/// One surface run.
#[derive(Debug, Clone)]
pub struct SurfaceRun {
    /// The folders above the scenario's, joined with `/`.
    pub set: String,
    /// `surface-3d`, `surface-4d`.
    pub scenario: String,
    /// `fixed-w`, `w-conditioned`, …
    pub design: String,
    /// Its `summary.json`.
    pub summary: SurfaceRunSummary,
}

/// Whether a `summary.json` is a surface run's (it has `deployments`).
pub fn is_surface(summary: &serde_json::Value) -> bool {
    summary["deployments"].is_array()
}

/// The run whose `summary.json` is `text`, at `rel` below the results folder.
pub fn from_summary(rel: &Path, text: &str) -> Result<SurfaceRun> {
    let parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    let n = parts.len();
    let layout = || format!("{}: expected [<set>/]surface-<d>d/<design>/seed-<k>/summary.json", rel.display());
    if n < 4 || !parts[n - 4].starts_with("surface-") || !parts[n - 2].starts_with("seed-") {
        anyhow::bail!(layout());
    }
    let summary: SurfaceRunSummary = serde_json::from_str(text).with_context(layout)?;
    Ok(SurfaceRun {
        set: parts[..n - 4].join("/"),
        scenario: parts[n - 4].clone(),
        design: parts[n - 3].clone(),
        summary,
    })
}

/// Whether `runs` has runs of this set and scenario.
pub fn has_block(runs: &[SurfaceRun], set: &str, scenario: &str) -> bool {
    runs.iter().any(|r| r.set == set && r.scenario == scenario)
}

/// The order designs are shown in: the baselines, one fixed plane, the same with
/// more entropy, the conditioned policy, then any other by name.
fn order(design: &str) -> (usize, &str) {
    let known = ["state-intrinsic", "smm", "fixed-w", "zig-zag", "w-conditioned", "w-conditioned-align-4"];
    (known.iter().position(|d| *d == design).unwrap_or(known.len()), design)
}

/// `k of n` seeds where `pass` holds for the deployment `planes` of `design`.
fn count(runs: &[&SurfaceRun], design: &str, planes: &str, pass: impl Fn(f64, f64) -> bool) -> Option<(usize, usize)> {
    let values: Vec<(f64, f64)> = runs
        .iter()
        .filter(|r| r.design == design)
        .flat_map(|r| r.summary.deployments.iter().filter(|d| d.planes == planes))
        .map(|d| (d.summary.coverage, d.summary.unsafe_rate))
        .collect();
    (!values.is_empty()).then(|| (values.iter().filter(|(c, u)| pass(*c, *u)).count(), values.len()))
}

/// A target: what it says, the design and plane schedule it concerns, and the
/// test of one seed's coverage and unsafe rate.
type Target = (&'static str, &'static str, &'static str, fn(f64, f64) -> bool);

/// The block of one set and scenario.
pub fn block(runs: &[SurfaceRun], set: &str, scenario: &str) -> Result<String> {
    let mut these: Vec<&SurfaceRun> = runs.iter().filter(|r| r.set == set && r.scenario == scenario).collect();
    these.sort_by(|a, b| (order(&a.design), a.summary.seed).cmp(&(order(&b.design), b.summary.seed)));
    let mut out = String::new();
    let seeds: std::collections::BTreeSet<u64> = these.iter().map(|r| r.summary.seed).collect();
    let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
    writeln!(
        out,
        "Runs: {} (seeds {}), simulator dynamics; each deployment with the policy's mean action (the targets are read from it) and with its sampled actions where measured.\n",
        these.len(),
        seeds.join(", ")
    )?;
    writeln!(out, "{}", surface::TABLE_HEADER)?;
    for r in &these {
        for row in surface::table_rows(&r.design, &r.summary) {
            writeln!(out, "{row}")?;
        }
    }
    writeln!(out)?;
    let claims: [Target; 9] = [
        (
            "the conditioned policy covers the surface (coverage ≥ 0.6), planes cycled",
            "w-conditioned",
            "cycle",
            |c, _| c >= 0.6,
        ),
        ("… planes drawn", "w-conditioned", "sample", |c, _| c >= 0.6),
        ("one fixed plane collapses (coverage ≤ 0.3)", "fixed-w", "fixed", |c, _| c <= 0.3),
        ("the conditioned policy is safe (unsafe ≤ 0.05), planes drawn", "w-conditioned", "sample", |_, u| u <= 0.05),
        ("… planes cycled", "w-conditioned", "cycle", |_, u| u <= 0.05),
        (
            "the conditioned policy with the alignment weight 4 covers the surface, planes cycled",
            "w-conditioned-align-4",
            "cycle",
            |c, _| c >= 0.6,
        ),
        ("… planes drawn", "w-conditioned-align-4", "sample", |c, _| c >= 0.6),
        ("… is safe, planes drawn", "w-conditioned-align-4", "sample", |_, u| u <= 0.05),
        ("… is safe, planes cycled", "w-conditioned-align-4", "cycle", |_, u| u <= 0.05),
    ];
    for (claim, design, planes, pass) in claims {
        if let Some((k, n)) = count(&these, design, planes, pass) {
            writeln!(out, "- {claim}: {k} of {n} seeds")?;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(design: &str, seed: u64, deployments: &[(&str, f64, f64)]) -> SurfaceRun {
        let deployments: Vec<serde_json::Value> = deployments
            .iter()
            .map(|(planes, coverage, unsafe_rate)| {
                serde_json::json!({"planes": planes, "summary": {
                    "episodes": 64, "coverage": coverage, "episode_coverage": 0.2, "unsafe_rate": unsafe_rate,
                    "surface_speed": 0.1, "parking_index": 0.0, "band_rate": 0.4, "distinct_planes": 1}})
            })
            .collect();
        let text = serde_json::json!({"dim": 3, "seed": seed, "updates": 10, "env_steps": 20, "wall_s": 1.0,
            "radius": 0.14, "deployments": deployments})
        .to_string();
        from_summary(Path::new(&format!("surface-3d/{design}/seed-{seed}/summary.json")), &text).unwrap()
    }

    #[test]
    fn the_targets_are_counted_over_seeds() {
        let runs = vec![
            run("w-conditioned", 1, &[("cycle", 0.99, 0.2), ("sample", 1.0, 0.04)]),
            run("w-conditioned", 0, &[("cycle", 0.5, 0.01), ("sample", 0.7, 0.1)]),
            run("fixed-w", 0, &[("fixed", 0.25, 0.0)]),
            run("fixed-w", 1, &[("fixed", 0.45, 0.0)]),
            run("w-conditioned-align-4", 0, &[("cycle", 0.9, 0.08), ("sample", 0.95, 0.03)]),
        ];
        let text = block(&runs, "", "surface-3d").unwrap();
        assert!(text.contains("Runs: 5 (seeds 0, 1)"), "{text}");
        assert!(text.contains("weight 4 covers the surface, planes cycled: 1 of 1 seeds"), "{text}");
        assert!(
            text.contains("- … is safe, planes drawn: 1 of 1 seeds\n- … is safe, planes cycled: 0 of 1 seeds"),
            "{text}"
        );
        assert!(text.contains("planes cycled: 1 of 2 seeds"), "{text}");
        assert!(text.contains("… planes drawn: 2 of 2 seeds"), "{text}");
        assert!(text.contains("(coverage ≤ 0.3): 1 of 2 seeds"), "{text}");
        assert!(text.contains("planes drawn: 1 of 2 seeds\n- … planes cycled: 1 of 2 seeds"), "{text}");
        // Fixed-w before w-conditioned, seeds in order.
        let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("| ") && !l.starts_with("| design")).collect();
        assert!(rows[0].starts_with("| fixed-w | fixed | mean | 0 | 0.250"), "{rows:?}");
        assert!(rows[2].starts_with("| w-conditioned | cycle | mean | 0 | 0.500"), "{rows:?}");
        assert!(!has_block(&runs, "", "surface-4d"));
    }

    #[test]
    fn a_misplaced_summary_is_named() {
        let err = from_summary(Path::new("fixed-w/seed-0/summary.json"), "{}").unwrap_err().to_string();
        assert!(err.contains("expected [<set>/]surface-<d>d/<design>/seed-<k>/summary.json"), "{err}");
    }
}
