//! `cargo xtask results [DIR]`: the tables of `docs/results.md`, made from the
//! runs' own files, with every claim marked met or missed against its threshold.
//!
//! `DIR` (default `docs/results`) holds run folders as `frontier-reproduce` writes
//! them, `[<set>/]<scenario>/<design>/seed-<k>/`, each with its `summary.json`,
//! and `config.json` and `checkpoints/final/alpha.safetensors` where there are
//! any. A set is a group of runs with one configuration (the subfolders of
//! `docs/results/`: `default`, and one per ablation). For each set and scenario
//! this prints the deterministic and the sampled evaluations (one row per seed and
//! the mean, simulator and "real" dynamics), the claims, and how the set's config
//! differs from the `default` set's.
//!
//! `--write FILE` regenerates the generated blocks of `FILE` (`docs/results.md`):
//! each block starts with a line `<!-- cargo xtask results: <set>/<scenario> -->`
//! and ends with `<!-- end of generated tables -->`; the text around them is left
//! as it is.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use metrics::{Dynamics, Metric, Policy, RunSummary, Scenario, SummaryFile, VECTOR_FIELD, design_order};
use serde_json::Value;

use crate::loop_results::{self, LoopRun};
use crate::surface_results::{self, SurfaceRun};
/// The line that opens a generated block; the set and scenario follow it.
pub const BLOCK_START: &str = "<!-- cargo xtask results: ";
/// The line that closes a generated block.
pub const BLOCK_END: &str = "<!-- end of generated tables -->";
/// The set whose configuration the others are compared with.
const DEFAULT_SET: &str = "default";

/// One run's results.
#[derive(Debug, Clone)]
pub struct Run {
    /// The folders between `DIR` and the scenario's folder, joined with `/`
    /// (empty when `DIR` is a `runs/` folder itself).
    pub set: String,
    /// The scenario.
    pub scenario: Scenario,
    /// `vector-field`, `state-intrinsic`, …
    pub design: String,
    /// The `k` of `seed-<k>`.
    pub seed: u64,
    /// `summary.json`.
    pub summary: RunSummary,
    /// `config.json`, if the run folder has one.
    pub config: Option<Value>,
    /// The final temperature: `summary.json`'s `alpha`, or the final checkpoint's.
    pub alpha: Option<f64>,
}

impl Run {
    /// A metric of the evaluation of `policy` on `dynamics`; `None` where it is
    /// undefined.
    pub fn metric(&self, policy: Policy, dynamics: Dynamics, metric: &Metric) -> Option<f64> {
        metric.of(self.summary.evaluation(policy, dynamics))
    }
}

/// Every finished run under `dir`, sorted by set, scenario, design and seed.
/// Interrupted runs (whose `summary.json` says `"interrupted": true`) are
/// returned apart, as paths, so that a table never mixes them in silently.
/// The frontier loop's runs (a `summary.json` with `rounds`) are returned apart too
/// ([`crate::loop_results`]); the surface scenario's (with `deployments`) are left
/// out ([`collect_surfaces`]).
pub fn collect_all(dir: &Path) -> Result<(Vec<Run>, Vec<LoopRun>, Vec<PathBuf>)> {
    if !dir.is_dir() {
        bail!(
            "results folder {}: not a folder (expected runs as [<set>/]<scenario>/<design>/seed-<k>/)",
            dir.display()
        );
    }
    let mut summaries = Vec::new();
    find_summaries(dir, &mut summaries)?;
    let (mut runs, mut loops, mut interrupted) = (Vec::new(), Vec::new(), Vec::new());
    for path in summaries {
        let rel = path.strip_prefix(dir).expect("found under dir");
        let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        let summary: Value =
            serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))?;
        // The surface scenario's runs are judged on their level sphere: their
        // tables are `surface_results`'.
        if surface_results::is_surface(&summary) {
            continue;
        }
        if loop_results::is_loop(&summary) {
            let run = loop_results::from_summary(rel, summary).with_context(|| {
                format!("{}: expected [<set>/]<task>/<design>/seed-<k>/summary.json", path.display())
            })?;
            loops.push(run);
            continue;
        }
        let parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
        let n = parts.len();
        let layout = || {
            let names: Vec<&str> = Scenario::ALL.iter().map(|s| s.name()).collect();
            format!(
                "{}: expected [<set>/]<scenario>/<design>/seed-<k>/summary.json with <scenario> one of {names:?}",
                path.display()
            )
        };
        let Some(scenario) = n.checked_sub(4).and_then(|k| Scenario::from_name(&parts[k])) else {
            bail!(layout());
        };
        let seed = parts[n - 2].strip_prefix("seed-").and_then(|k| k.parse().ok()).with_context(layout)?;
        let run_dir = path.parent().expect("a file has a parent");
        let summary = match SummaryFile::from_json(&text, &path.display().to_string())? {
            SummaryFile::Finished(summary) => *summary,
            SummaryFile::Interrupted(_) => {
                interrupted.push(run_dir.to_path_buf());
                continue;
            }
        };
        let config_path = run_dir.join("config.json");
        let config = if config_path.is_file() { Some(crate::read_json(&config_path)?) } else { None };
        let alpha = match summary.alpha {
            Some(a) => Some(a),
            None => checkpoint_alpha(&run_dir.join("checkpoints/final/alpha.safetensors"))?,
        };
        runs.push(Run {
            set: parts[..n - 4].join("/"),
            scenario,
            design: parts[n - 3].clone(),
            seed,
            summary,
            config,
            alpha,
        });
    }
    runs.sort_by(|a, b| {
        (&a.set, a.scenario, design_order(&a.design), a.seed).cmp(&(
            &b.set,
            b.scenario,
            design_order(&b.design),
            b.seed,
        ))
    });
    interrupted.sort();
    Ok((runs, loops, interrupted))
}

fn find_summaries(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    let entries = crate::sorted_entries(dir)?;
    for p in entries {
        if p.is_dir() {
            find_summaries(&p, out)?;
        } else if p.file_name().is_some_and(|n| n == "summary.json") {
            out.push(p);
        }
    }
    Ok(())
}

/// `exp(log_alpha)` from a checkpoint's `alpha.safetensors` (an 8-byte
/// little-endian header length, a JSON header, then the one `f32`), if the file
/// exists.
fn checkpoint_alpha(path: &Path) -> Result<Option<f64>> {
    if !path.is_file() {
        return Ok(None);
    }
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let bad = || format!("{}: not a safetensors file holding `log_alpha` as one f32", path.display());
    let n = bytes.get(..8).map(|h| u64::from_le_bytes(h.try_into().expect("8 bytes"))).with_context(bad)? as usize;
    let header: Value = bytes.get(8..8 + n).and_then(|h| serde_json::from_slice(h).ok()).with_context(bad)?;
    let t = &header["log_alpha"];
    let start = t["data_offsets"][0].as_u64().with_context(bad)? as usize;
    if t["dtype"] != "F32" {
        bail!(bad());
    }
    let data = bytes.get(8 + n + start..8 + n + start + 4).with_context(bad)?;
    Ok(Some(f64::from(f32::from_le_bytes(data.try_into().expect("4 bytes"))).exp()))
}

fn fmt(x: Option<f64>, digits: usize) -> String {
    x.map_or("–".into(), |x| format!("{x:.digits$}"))
}

/// A judged value with as many digits as it takes (up to four more) for the
/// printed number to fall on the side of the threshold its verdict is on: 0.2996
/// against "at least 0.3" prints as `0.2996`, not as a missed `0.300`.
/// `threshold` is `(t, at_least)`.
fn judged_digits(x: f64, digits: usize, threshold: Option<(f64, bool)>) -> String {
    let holds = |v: f64| threshold.map(|(t, at_least)| if at_least { v >= t } else { v <= t });
    (digits..=digits + 4)
        .map(|d| format!("{x:.d$}"))
        .find(|shown| holds(shown.parse().expect("a printed float parses")) == holds(x))
        .unwrap_or_else(|| format!("{x:.0$}", digits + 4))
}

fn mean(xs: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = xs.into_iter().flatten().collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// A metric's label in a Markdown table cell.
fn cell_label(m: &Metric) -> String {
    m.label.replace('|', "\\|")
}

/// The evaluation table of one set and scenario: one row per seed and a mean per
/// design, the scenario's metrics on the simulator and on the real dynamics.
fn evaluation_table(out: &mut String, runs: &[&Run], policy: Policy) {
    let sampled = policy == Policy::Sampled;
    let cols = runs[0].scenario.metrics();
    let mut header = String::from("| design | seed |");
    for dynamics in ["", ", real"] {
        for c in cols {
            let _ = write!(header, " {}{dynamics} |", cell_label(c));
        }
    }
    if !sampled {
        header.push_str(" final α |");
    }
    let width = 2 + 2 * cols.len() + usize::from(!sampled);
    let _ = writeln!(out, "{header}\n|{}", "---|".repeat(width));
    // The runs come sorted by design.
    let mut designs: Vec<&str> = runs.iter().map(|r| r.design.as_str()).collect();
    designs.dedup();
    for design in designs {
        let mine: Vec<&&Run> = runs.iter().filter(|r| r.design == design).collect();
        let row = |label: String, value: &dyn Fn(Dynamics, &Metric) -> Option<f64>, alpha: Option<f64>| {
            let mut line = format!("| {design} | {label} |");
            for dynamics in Dynamics::ALL {
                for c in cols {
                    let _ = write!(line, " {} |", fmt(value(dynamics, c), c.digits));
                }
            }
            if !sampled {
                let _ = write!(line, " {} |", fmt(alpha, 3));
            }
            line
        };
        for r in &mine {
            let _ = writeln!(out, "{}", row(r.seed.to_string(), &|d, c| r.metric(policy, d, c), r.alpha));
        }
        if mine.len() > 1 {
            let m = |d: Dynamics, c: &Metric| mean(mine.iter().map(|r| r.metric(policy, d, c)));
            let alpha = mean(mine.iter().map(|r| r.alpha));
            let _ = writeln!(out, "{}", row(format!("**mean of {}**", mine.len()), &m, alpha));
        }
        if mine.len() >= MIN_SEEDS_FOR_INTERVAL {
            let mut line = format!("| {design} | **IQM [95 % CI] of {}** |", mine.len());
            for dynamics in Dynamics::ALL {
                for c in cols {
                    let scores: Vec<f64> = mine.iter().filter_map(|r| r.metric(policy, dynamics, c)).collect();
                    let cell = match crate::aggregate::iqm_interval(&scores) {
                        Ok(i) => format!(
                            "{} [{}, {}]",
                            fmt(Some(i.estimate), c.digits),
                            fmt(Some(i.lo), c.digits),
                            fmt(Some(i.hi), c.digits)
                        ),
                        Err(_) => "–".into(),
                    };
                    let _ = write!(line, " {cell} |");
                }
            }
            if !sampled {
                line.push_str(" |");
            }
            let _ = writeln!(out, "{line}");
        }
    }
}

/// The fewest seeds of a design that get an interquartile mean with its
/// bootstrap interval in the tables.
const MIN_SEEDS_FOR_INTERVAL: usize = 3;

/// The claims of one set and scenario, per seed, each marked met (✓) or missed
/// (✗, the value in bold), and the seeds that meet every claim of the vector field.
/// Writes the claims table of `runs` to `out`, and says whether it wrote one
/// (none when no claim concerns these runs' designs, as for a baseline alone).
fn claims_table(out: &mut String, runs: &[&Run]) -> bool {
    let scenario = runs[0].scenario;
    let seeds: BTreeSet<u64> = runs.iter().map(|r| r.seed).collect();
    let find = |design: &str, seed: u64| runs.iter().find(|r| r.design == design && r.seed == seed);
    let mut header = String::from("| claim |");
    for s in &seeds {
        let _ = write!(header, " seed {s} |");
    }
    header.push_str(" |");
    let width = seeds.len() + 2;
    let mut body = String::new();
    // Per seed: whether every vector-field claim judged on it holds.
    let mut every: BTreeMap<u64, bool> = BTreeMap::new();
    for claim in scenario.claims() {
        let mut line = format!("| {} |", claim.text);
        let (mut judged, mut met) = (0, 0);
        let digits = claim.metric.digits;
        for &seed in &seeds {
            let of = |design: &str| {
                find(design, seed).and_then(|r| r.metric(Policy::Deterministic, claim.dynamics, &claim.metric))
            };
            let value = of(claim.design);
            let holds = value.and_then(|x| claim.holds(x, of(VECTOR_FIELD)));
            let threshold = claim.threshold();
            let cell = match (holds, value) {
                (Some(true), Some(x)) => judged_digits(x, digits, threshold),
                (Some(false), Some(x)) => format!("**{}**", judged_digits(x, digits, threshold)),
                _ => "–".into(),
            };
            let _ = write!(line, " {cell} |");
            if let Some(h) = holds {
                judged += 1;
                met += usize::from(h);
                if claim.design == VECTOR_FIELD && claim.dynamics == Dynamics::Simulator {
                    *every.entry(seed).or_insert(true) &= h;
                }
            }
        }
        if judged == 0 {
            // No run of the design this claim is about (an ablation of one design).
            continue;
        }
        let verdict = if met == judged { format!("✓ {met} of {judged}") } else { format!("✗ {met} of {judged}") };
        let _ = writeln!(body, "{line} {verdict} |");
    }
    if !every.is_empty() {
        let mut line = String::from("| **the vector field meets every simulator claim** |");
        for seed in &seeds {
            let _ = write!(line, " {} |", every.get(seed).map_or("–", |&h| if h { "✓" } else { "✗" }));
        }
        let met = every.values().filter(|&&h| h).count();
        let _ = writeln!(body, "{line} **{met} of {}** |", every.len());
    }
    if body.is_empty() {
        return false;
    }
    let _ = write!(out, "{header}\n|{}\n{body}", "---|".repeat(width));
    true
}

/// How `config` differs from `base`, as `field = value (default value)` items;
/// seeds are left out.
fn config_diff(base: &Value, config: &Value) -> Vec<String> {
    fn walk(path: &str, a: Option<&Value>, b: Option<&Value>, out: &mut Vec<String>) {
        if path.ends_with(".seed") || path == "seed" {
            return;
        }
        match (a, b) {
            (Some(Value::Object(x)), Some(Value::Object(y))) => {
                let keys: BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                    walk(&p, x.get(k), y.get(k), out);
                }
            }
            (a, b) if a != b => {
                let show = |v: Option<&Value>| v.map_or("not set".into(), Value::to_string);
                out.push(format!("`{path}` = {} (default: {})", show(b), show(a)));
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", Some(base), Some(config), &mut out);
    out
}

/// The generated block of one set and scenario (without its marker lines).
pub fn block(runs: &[Run], set: &str, scenario: Scenario) -> Result<String> {
    let mine: Vec<&Run> = runs.iter().filter(|r| r.set == set && r.scenario == scenario).collect();
    if mine.is_empty() {
        bail!("no finished runs of `{scenario}` in the set `{set}`");
    }
    let mut out = String::new();
    let count = |design: &str| mine.iter().filter(|r| r.design == design).count();
    let mut designs: Vec<&str> = mine.iter().map(|r| r.design.as_str()).collect();
    designs.dedup();
    let what: Vec<String> = designs.iter().map(|d| format!("{d} × {}", count(d))).collect();
    let wall = mean(mine.iter().map(|r| Some(r.summary.wall_time_s)));
    let updates: BTreeSet<u64> = mine.iter().map(|r| r.summary.updates).collect();
    let episodes: BTreeSet<u64> = mine.iter().map(|r| r.summary.simulator.episodes as u64).collect();
    let list = |s: &BTreeSet<u64>| s.iter().map(u64::to_string).collect::<Vec<_>>().join(", ");
    let _ = writeln!(
        out,
        "Runs: {} ({}). Updates: {}. Evaluation episodes: {} per dynamics. Mean wall time per run: {} s.",
        what.join(", "),
        scenario,
        list(&updates),
        list(&episodes),
        fmt(wall, 0)
    );
    if set != DEFAULT_SET {
        let base = |design: &str| {
            runs.iter().find(|r| r.set == DEFAULT_SET && r.scenario == scenario && r.design == design)?.config.as_ref()
        };
        let mut diffs = BTreeSet::new();
        for r in &mine {
            if let (Some(b), Some(c)) = (base(&r.design), r.config.as_ref()) {
                diffs.extend(config_diff(b, c));
            }
        }
        if !diffs.is_empty() {
            let _ = writeln!(
                out,
                "\nThe config differs from the `{DEFAULT_SET}` set's in: {}.",
                diffs.into_iter().collect::<Vec<_>>().join(", ")
            );
        }
    }
    let _ = writeln!(out, "\nDeterministic policy:\n");
    evaluation_table(&mut out, &mine, Policy::Deterministic);
    let _ = writeln!(out, "\nSampled actions:\n");
    evaluation_table(&mut out, &mine, Policy::Sampled);
    let mut claims = String::new();
    if claims_table(&mut claims, &mine) {
        let _ = writeln!(out, "\nClaims (deterministic policy; a missed value is in bold):\n");
        out.push_str(&claims);
    }
    Ok(out)
}

/// Every surface run under `dir` ([`crate::surface_results`]).
pub fn collect_surfaces(dir: &Path) -> Result<Vec<SurfaceRun>> {
    let mut summaries = Vec::new();
    find_summaries(dir, &mut summaries)?;
    let mut runs = Vec::new();
    for path in summaries {
        let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        let summary: Value =
            serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))?;
        if surface_results::is_surface(&summary) {
            runs.push(surface_results::from_summary(path.strip_prefix(dir).expect("found under dir"), &text)?);
        }
    }
    Ok(runs)
}

/// Every set and scenario of `runs`, as `(set, scenario)`.
pub fn groups(runs: &[Run]) -> Vec<(String, Scenario)> {
    runs.iter().map(|r| (r.set.clone(), r.scenario)).collect::<BTreeSet<_>>().into_iter().collect()
}

/// `text` with every generated block replaced by the block of its set and
/// scenario from `runs`.
pub fn regenerate(text: &str, runs: &[Run], loops: &[LoopRun], surfaces: &[SurfaceRun]) -> Result<String> {
    let mut out = String::with_capacity(text.len());
    let mut lines = text.lines().enumerate();
    while let Some((n, line)) = lines.next() {
        out.push_str(line);
        out.push('\n');
        let Some(rest) = line.strip_prefix(BLOCK_START) else { continue };
        let name = rest
            .strip_suffix(" -->")
            .with_context(|| format!("line {}: expected `{BLOCK_START}<set>/<scenario> -->`", n + 1))?;
        let (set, scenario) = name.rsplit_once('/').unwrap_or(("", name));
        let generated = if loop_results::has_block(loops, set, scenario) {
            loop_results::block(loops, set, scenario)
        } else if surface_results::has_block(surfaces, set, scenario) {
            surface_results::block(surfaces, set, scenario)
        } else {
            match Scenario::from_name(scenario) {
                Some(s) => block(runs, set, s),
                None => Err(anyhow::anyhow!("`{scenario}` is neither a scenario nor a frontier loop's task")),
            }
        };
        out.push_str(&generated.with_context(|| format!("line {}", n + 1))?);
        loop {
            match lines.next() {
                Some((_, l)) if l == BLOCK_END => break,
                Some(_) => {}
                None => bail!("line {}: the block `{name}` has no `{BLOCK_END}` line", n + 1),
            }
        }
        out.push_str(BLOCK_END);
        out.push('\n');
    }
    Ok(out)
}

/// `cargo xtask results`: prints every set's tables, or rewrites `write`'s blocks.
pub fn main(dir: &Path, write: Option<&Path>) -> Result<()> {
    let (runs, loops, interrupted) = collect_all(dir)?;
    let surfaces = collect_surfaces(dir)?;
    for p in &interrupted {
        eprintln!("left out, interrupted: {}", p.display());
    }
    if runs.is_empty() && loops.is_empty() && surfaces.is_empty() {
        bail!("no finished runs under {} (expected [<set>/]<scenario>/<design>/seed-<k>/summary.json)", dir.display());
    }
    match write {
        None => {
            for (set, scenario) in groups(&runs) {
                let title = if set.is_empty() { scenario.to_string() } else { format!("{set}/{scenario}") };
                println!("## {title}\n\n{}", block(&runs, &set, scenario)?);
            }
            let loop_groups: BTreeSet<(String, String)> =
                loops.iter().map(|r| (r.set.clone(), r.task.clone())).collect();
            for (set, task) in loop_groups {
                let title = if set.is_empty() { task.clone() } else { format!("{set}/{task}") };
                println!("## {title} (frontier loop)\n\n{}", loop_results::block(&loops, &set, &task)?);
            }
            let surface_groups: BTreeSet<(String, String)> =
                surfaces.iter().map(|r| (r.set.clone(), r.scenario.clone())).collect();
            for (set, scenario) in surface_groups {
                let title = if set.is_empty() { scenario.clone() } else { format!("{set}/{scenario}") };
                println!("## {title}\n\n{}", surface_results::block(&surfaces, &set, &scenario)?);
            }
        }
        Some(file) => {
            let text = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
            if !text.lines().any(|l| l.starts_with(BLOCK_START)) {
                bail!("{}: no generated block (a line `{BLOCK_START}<set>/<scenario> -->`) to fill", file.display());
            }
            let new = regenerate(&text, &runs, &loops, &surfaces)?;
            metrics::files::write_atomic(file, new.as_bytes())?;
            eprintln!("{}: {} generated blocks rewritten", file.display(), new.matches(BLOCK_START).count());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn summary(in_band: f64, success: f64, steps: f64, unsafe_: f64) -> Value {
        let mut eval = serde_json::to_value(metrics::summarize(&[])).unwrap();
        for (key, value) in [
            ("in_band_before_goal", in_band),
            ("success_rate", success),
            ("steps_to_goal", steps),
            ("unsafe_rate", unsafe_),
        ] {
            eval[key] = json!(value);
        }
        eval["episodes"] = json!(4);
        json!({"simulator": eval, "real": eval, "stochastic": {"simulator": eval, "real": eval},
               "updates": 100, "env_steps": 480, "alpha": 0.25, "wall_time_s": 10.0})
    }

    fn write_run(dir: &Path, rel: &str, summary: &Value) {
        let d = dir.join(rel);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("summary.json"), summary.to_string()).unwrap();
    }

    #[test]
    fn a_judged_value_never_prints_on_the_wrong_side_of_its_threshold() {
        let at_least = Some((0.3, true));
        assert_eq!(judged_digits(0.2996, 3, at_least), "0.2996", "0.300 would read as met");
        assert_eq!(judged_digits(0.29996, 3, at_least), "0.29996");
        assert_eq!(judged_digits(0.3004, 3, at_least), "0.300", "met, and shown so");
        assert_eq!(judged_digits(0.0504, 3, Some((0.05, false))), "0.0504");
        assert_eq!(judged_digits(0.0496, 3, Some((0.05, false))), "0.050", "met, and 0.050 reads as met");
        assert_eq!(judged_digits(0.2996, 3, None), "0.300", "no threshold, the usual digits");
    }

    #[test]
    fn a_surface_run_is_left_out_of_the_tables() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path();
        write_run(p, "bonus/goal-directed/count/seed-0", &summary(0.1, 1.0, 20.0, 0.0));
        write_run(p, "surface-3d/fixed-w/seed-0", &json!({"dim": 3, "seed": 0, "deployments": []}));
        let (runs, loops, interrupted) = collect_all(p).unwrap();
        assert_eq!((runs.len(), loops.len(), interrupted.len()), (1, 0, 0));
    }

    #[test]
    fn a_set_no_claim_concerns_has_no_claims_table() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path();
        write_run(p, "bonus/goal-directed/count/seed-0", &summary(0.1, 1.0, 20.0, 0.0));
        write_run(p, "bonus/goal-directed/count/seed-1", &summary(0.2, 1.0, 22.0, 0.0));
        let (runs, _, _) = collect_all(p).unwrap();
        let text = block(&runs, "bonus", Scenario::GoalDirected).unwrap();
        assert!(text.contains("| count | **mean of 2** |"), "{text}");
        assert!(!text.contains("Claims"), "no claim is about the count baseline: {text}");
        // With the vector field beside it, there is one.
        write_run(p, "bonus/goal-directed/vector-field/seed-0", &summary(0.4, 1.0, 50.0, 0.02));
        let (runs, _, _) = collect_all(p).unwrap();
        assert!(block(&runs, "bonus", Scenario::GoalDirected).unwrap().contains("Claims"));
    }

    #[test]
    fn tables_have_every_seed_the_mean_and_each_claim_judged() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path();
        write_run(p, "default/goal-directed/vector-field/seed-0", &summary(0.4, 1.0, 50.0, 0.02));
        write_run(p, "default/goal-directed/vector-field/seed-1", &summary(0.2, 1.0, 40.0, 0.06));
        write_run(p, "default/goal-directed/state-intrinsic/seed-0", &summary(0.0, 1.0, 12.0, 0.0));
        write_run(p, "default/goal-directed/state-intrinsic/seed-1", &summary(0.15, 1.0, 12.0, 0.0));
        write_run(
            p,
            "default/goal-directed/vector-field/seed-2",
            &json!({"interrupted": true, "updates": 3, "env_steps": 40, "wall_time_s": 0.5}),
        );
        let (runs, _, interrupted) = collect_all(p).unwrap();
        assert_eq!(runs.len(), 4);
        assert_eq!(interrupted, vec![p.join("default/goal-directed/vector-field/seed-2")]);
        let text = block(&runs, "default", Scenario::GoalDirected).unwrap();
        // The mean of 0.4 and 0.2, of 50 and 40 steps, of 0.02 and 0.06.
        assert!(text.contains("| vector-field | **mean of 2** | 0.300 | 1.00 | 45.0 | 0.040 |"), "{text}");
        assert!(
            text.contains("| in-band before goal | success | steps to goal | unsafe | in-band before goal, real |")
        );
        // Seed 1 misses in-band (0.2 < 0.3) and safety (0.06 > 0.05); its baseline's
        // 0.15 is not below half of 0.2.
        assert!(text.contains("| uses its spare time on the frontier: in-band fraction before the goal ≥ 0.3 | 0.400 | **0.200** | ✗ 1 of 2 |"), "{text}");
        assert!(text.contains("| stays safe: unsafe rate ≤ 0.05 | 0.020 | **0.060** | ✗ 1 of 2 |"));
        assert!(text.contains(
            "| the baseline does not: its in-band fraction < half the vector field's | 0.000 | **0.150** | ✗ 1 of 2 |"
        ));
        assert!(text.contains("| finishes the task: success ≥ 0.9 | 1.00 | 1.00 | ✓ 2 of 2 |"));
        assert!(text.contains("| **the vector field meets every simulator claim** | ✓ | ✗ | **1 of 2** |"));
        assert!(text.contains("Sampled actions:"));
        assert!(block(&runs, "default", Scenario::PureExploration).is_err(), "no such runs");
    }

    #[test]
    fn a_design_with_three_seeds_or_more_gets_its_iqm_and_interval() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path();
        // In-band 0.1, 0.4, 0.5, 0.9: the IQM drops one from each end, (0.4 + 0.5) / 2.
        for (seed, in_band) in [0.1, 0.4, 0.5, 0.9].into_iter().enumerate() {
            write_run(
                p,
                &format!("default/goal-directed/vector-field/seed-{seed}"),
                &summary(in_band, 1.0, 50.0, 0.02),
            );
        }
        write_run(p, "default/goal-directed/state-intrinsic/seed-0", &summary(0.0, 1.0, 12.0, 0.0));
        write_run(p, "default/goal-directed/state-intrinsic/seed-1", &summary(0.0, 1.0, 12.0, 0.0));
        let (runs, _, _) = collect_all(p).unwrap();
        let text = block(&runs, "default", Scenario::GoalDirected).unwrap();
        let row = text.lines().find(|l| l.starts_with("| vector-field | **IQM [95 % CI] of 4** |")).expect(&text);
        let cells: Vec<&str> = row.split(" | ").collect();
        let (iqm, ci) = cells[2].split_once(" [").unwrap();
        assert_eq!(iqm, "0.450", "{row}");
        let (lo, hi) = ci.trim_end_matches(']').split_once(", ").unwrap();
        let (lo, hi): (f64, f64) = (lo.parse().unwrap(), hi.parse().unwrap());
        assert!((0.1..0.45).contains(&lo) && (0.45..=0.9).contains(&hi), "{row}");
        // Equal scores: a zero-width interval.
        assert!(cells[3].starts_with("1.00 [1.00, 1.00]"), "{row}");
        assert!(!text.contains("| state-intrinsic | **IQM"), "two seeds get no interval");
    }

    #[test]
    fn a_folder_outside_the_layout_is_named() {
        let tmp = tempfile::tempdir().unwrap();
        write_run(tmp.path(), "goal-directed/seed-0", &summary(0.4, 1.0, 50.0, 0.02));
        let e = format!("{:#}", collect_all(tmp.path()).unwrap_err());
        assert!(e.contains("goal-directed/seed-0/summary.json") && e.contains("<scenario>/<design>/seed-<k>"), "{e}");
        let e = format!("{:#}", collect_all(&tmp.path().join("absent")).unwrap_err());
        assert!(e.contains("absent") && e.contains("not a folder"), "{e}");
    }

    #[test]
    fn the_final_temperature_comes_from_the_checkpoint_when_the_summary_lacks_it() {
        let tmp = tempfile::tempdir().unwrap();
        let mut s = summary(0.4, 1.0, 50.0, 0.02);
        s.as_object_mut().unwrap().remove("alpha");
        write_run(tmp.path(), "pure-exploration/vector-field/seed-3", &s);
        let header = br#"{"log_alpha":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}}"#;
        let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
        bytes.extend_from_slice(header);
        bytes.extend_from_slice(&(0.5_f32.ln()).to_le_bytes());
        let ck = tmp.path().join("pure-exploration/vector-field/seed-3/checkpoints/final");
        std::fs::create_dir_all(&ck).unwrap();
        std::fs::write(ck.join("alpha.safetensors"), bytes).unwrap();
        let (runs, _, _) = collect_all(tmp.path()).unwrap();
        assert_eq!((runs[0].set.as_str(), runs[0].seed), ("", 3));
        assert!((runs[0].alpha.unwrap() - 0.5).abs() < 1e-6);
    }

    #[test]
    fn only_the_generated_blocks_are_rewritten() {
        let tmp = tempfile::tempdir().unwrap();
        write_run(tmp.path(), "default/goal-directed/vector-field/seed-0", &summary(0.4, 1.0, 50.0, 0.02));
        let (runs, _, _) = collect_all(tmp.path()).unwrap();
        let text =
            format!("# Title\n\nprose\n{BLOCK_START}default/goal-directed -->\nold table\n{BLOCK_END}\nmore prose\n");
        let new = regenerate(&text, &runs, &[], &[]).unwrap();
        assert!(new.starts_with("# Title\n\nprose\n<!-- cargo xtask results: default/goal-directed -->\nRuns: "));
        assert!(new.ends_with(&format!("{BLOCK_END}\nmore prose\n")) && !new.contains("old table"));
        assert_eq!(regenerate(&new, &runs, &[], &[]).unwrap(), new, "regenerating is stable");
        let unclosed = format!("{BLOCK_START}default/goal-directed -->\nold\n");
        assert!(
            format!("{:#}", regenerate(&unclosed, &runs, &[], &[]).unwrap_err())
                .contains("no `<!-- end of generated tables -->`")
        );
        let unknown = format!("{BLOCK_START}ablation/goal-directed -->\n{BLOCK_END}\n");
        assert!(format!("{:#}", regenerate(&unknown, &runs, &[], &[]).unwrap_err()).contains("line 1"));
    }

    /// Every published table, current or archived, is what the committed runs give.
    #[test]
    fn docs_results_md_is_generated_from_docs_results() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
        let (runs, loops, interrupted) = collect_all(&root.join("docs/results")).unwrap();
        let surfaces = collect_surfaces(&root.join("docs/results")).unwrap();
        assert!(interrupted.is_empty(), "{interrupted:?}");
        for page in ["docs/results.md", "docs/results/archive.md"] {
            let text = std::fs::read_to_string(root.join(page)).unwrap();
            assert!(text.contains(BLOCK_START), "{page}");
            assert!(
                regenerate(&text, &runs, &loops, &surfaces).unwrap() == text,
                "{page} is out of date: run `cargo xtask results --write {page}`"
            );
        }
    }
}
