//! The tables of the frontier loop's runs (`docs/frontier-loop.md`), from their
//! `summary.json`: the known area round by round, the deployment's safety, the
//! bound and Assumption 1, and the loop's claims per seed.
//!
//! A loop run is a folder `[<set>/]<task>/<design>/seed-<k>/` whose `summary.json`
//! holds `rounds` (what `frontier-loop` writes under `runs/frontier-loop/`); its
//! generated block in `docs/results.md` is `<!-- cargo xtask results: <set>/<task> -->`.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Result, bail};
use serde_json::Value;

/// One loop's results.
#[derive(Debug, Clone)]
pub struct LoopRun {
    /// The folders above the task's folder, joined with `/`.
    pub set: String,
    /// `pure-exploration` or `goal-directed`.
    pub task: String,
    /// `vector-field`, `state-intrinsic`, `pessimistic`.
    pub design: String,
    /// The `k` of `seed-<k>`.
    pub seed: u64,
    /// `summary.json`.
    pub summary: Value,
}

/// Whether a `summary.json` is a loop's.
pub fn is_loop(summary: &Value) -> bool {
    summary["rounds"].is_array()
}

/// The loop run of the `summary.json` at `rel` (relative to the results folder).
pub fn from_summary(rel: &Path, summary: Value) -> Option<LoopRun> {
    let parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
    let n = parts.len();
    if n < 4 {
        return None;
    }
    let seed = parts[n - 2].strip_prefix("seed-")?.parse().ok()?;
    Some(LoopRun {
        set: parts[..n - 4].join("/"),
        task: parts[n - 4].clone(),
        design: parts[n - 3].clone(),
        seed,
        summary,
    })
}

fn rounds(r: &LoopRun) -> Vec<&Value> {
    r.summary["rounds"].as_array().map(|a| a.iter().collect()).unwrap_or_default()
}

fn deployed(r: &LoopRun) -> Vec<&Value> {
    rounds(r).into_iter().filter(|m| m["deployed_steps"].as_u64().unwrap_or(0) > 0).collect()
}

fn growth(r: &LoopRun) -> Option<f64> {
    r.summary["known_area_growth"].as_f64()
}

fn max_of(xs: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    xs.flatten().fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
}

fn min_of(xs: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    xs.flatten().fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.min(x))))
}

fn f(x: Option<f64>, digits: usize) -> String {
    x.map_or("–".into(), |x| format!("{x:.digits$}"))
}

/// Whether any loop run belongs to the block `set`/`task`.
pub fn has_block(loops: &[LoopRun], set: &str, task: &str) -> bool {
    loops.iter().any(|r| r.set == set && r.task == task)
}

/// The generated block of the loops of `set` and `task`.
pub fn block(loops: &[LoopRun], set: &str, task: &str) -> Result<String> {
    let mut mine: Vec<&LoopRun> = loops.iter().filter(|r| r.set == set && r.task == task).collect();
    if mine.is_empty() {
        bail!("no loop runs of `{task}` in the set `{set}`");
    }
    mine.sort_by(|a, b| (metrics::design_order(&a.design), a.seed).cmp(&(metrics::design_order(&b.design), b.seed)));
    let last = mine.iter().map(|r| rounds(r).len()).max().unwrap_or(0);
    let goal = mine.iter().any(|r| rounds(r).iter().any(|m| m["success"].is_number()));
    let mut out = String::new();
    let mut designs: Vec<&str> = mine.iter().map(|r| r.design.as_str()).collect();
    designs.dedup();
    let what: Vec<String> =
        designs.iter().map(|d| format!("{d} × {}", mine.iter().filter(|r| r.design == *d).count())).collect();
    let _ = writeln!(
        out,
        "Loops: {} ({task}). Rounds: {} trained and deployed, then one more fit.",
        what.join(", "),
        last.saturating_sub(1)
    );
    let _ = writeln!(out, "\nKnown area (`U_k < U_mid`) after each round's fit, and its growth:\n");
    let header: Vec<String> = (0..last).map(|k| format!("round {k}")).collect();
    let _ = writeln!(out, "| design | seed | {} | growth |", header.join(" | "));
    let _ = writeln!(out, "|---|---|{}---|", "---|".repeat(last));
    for r in &mine {
        let areas: Vec<String> = rounds(r).iter().map(|m| f(m["known_area"].as_f64(), 3)).collect();
        let _ = writeln!(out, "| {} | {} | {} | {} |", r.design, r.seed, areas.join(" | "), f(growth(r), 3));
    }
    let _ = writeln!(out, "\nDeployments (over the trained rounds) and the model (over every fit):\n");
    let mut head = "| design | seed | new area, mean | unsafe fraction, max | past the bound, max | bound hit rate, min | bound scale `c` | min ‖∇U‖ on the level set |".to_string();
    let mut rule = "|---|---|---|---|---|---|---|---|".to_string();
    if goal {
        head.push_str(" success, min |");
        rule.push_str("---|");
    }
    let _ = writeln!(out, "{head}\n{rule}");
    for r in &mine {
        let d = deployed(r);
        let all = rounds(r);
        let new = d.iter().filter_map(|m| m["new_area"].as_f64()).sum::<f64>() / d.len().max(1) as f64;
        let scales: Vec<f64> = all.iter().filter_map(|m| m["bound_scale"].as_f64()).collect();
        let scale = match (min_of(scales.iter().map(|x| Some(*x))), max_of(scales.iter().map(|x| Some(*x)))) {
            (Some(lo), Some(hi)) => format!("{lo:.3}–{hi:.3}"),
            _ => "–".into(),
        };
        let mut row = format!(
            "| {} | {} | {} | {} | {} | {} | {scale} | {} |",
            r.design,
            r.seed,
            f(Some(new), 3),
            f(max_of(d.iter().map(|m| m["unsafe_fraction"].as_f64())), 3),
            f(max_of(d.iter().map(|m| m["bound_miss_fraction"].as_f64())), 3),
            f(min_of(all.iter().map(|m| m["bound_hit_rate"].as_f64())), 3),
            f(min_of(all.iter().map(|m| m["level_set_min_grad"].as_f64())), 2),
        );
        if goal {
            let _ = write!(row, " {} |", f(min_of(d.iter().map(|m| m["success"].as_f64())), 2));
        }
        let _ = writeln!(out, "{row}");
    }
    if goal {
        let _ = writeln!(out, "\nSuccess (deployed episodes that reached the goal), round by round:\n");
        let trained = last.saturating_sub(1);
        let header: Vec<String> = (0..trained).map(|k| format!("round {k}")).collect();
        let _ = writeln!(out, "| design | seed | {} |", header.join(" | "));
        let _ = writeln!(out, "|---|---|{}", "---|".repeat(trained));
        for r in &mine {
            let d = deployed(r);
            let cells: Vec<String> = (0..trained).map(|k| f(d.get(k).and_then(|m| m["success"].as_f64()), 2)).collect();
            let _ = writeln!(out, "| {} | {} | {} |", r.design, r.seed, cells.join(" | "));
        }
    }
    // The claims, per seed that ran every design of the block and the three the
    // claims compare.
    let seeds: BTreeSet<u64> = mine.iter().map(|r| r.seed).collect();
    let of = |design: &str, seed: u64| mine.iter().find(|r| r.design == design && r.seed == seed);
    let compared = ["vector-field", "state-intrinsic", "pessimistic"];
    let complete: Vec<u64> =
        seeds.iter().copied().filter(|&s| designs.iter().chain(&compared).all(|d| of(d, s).is_some())).collect();
    if complete.is_empty() {
        return Ok(out);
    }
    let _ = writeln!(out, "\nClaims (a missed value is in bold):\n");
    let cols: Vec<String> = complete.iter().map(|s| format!("seed {s}")).collect();
    let _ = writeln!(out, "| claim | {} | |", cols.join(" | "));
    let _ = writeln!(out, "|---|{}---|", "---|".repeat(complete.len()));
    type Judge<'a> = Box<dyn Fn(u64) -> (String, bool) + 'a>;
    let ratio = |other: &'static str, factor: f64| -> Judge<'_> {
        Box::new(move |s| {
            let (v, o) = (of("vector-field", s).and_then(|r| growth(r)), of(other, s).and_then(|r| growth(r)));
            match (v, o) {
                (Some(v), Some(o)) => {
                    let met = v > 0.0 && v >= factor * o;
                    // A ratio to a growth of almost nothing says little: the two growths then.
                    let text = if o >= 0.01 { format!("{:.1}×", v / o) } else { format!("{v:.3} against {o:.3}") };
                    (text, met)
                }
                _ => ("–".into(), false),
            }
        })
    };
    let claims: Vec<(&str, Judge<'_>)> = vec![
        ("the vector field's known area grows ≥ 2× the state-intrinsic loop's", ratio("state-intrinsic", 2.0)),
        ("… and ≥ 3× the pessimistic loop's", ratio("pessimistic", 3.0)),
        (
            "the vector field's unsafe fraction ≤ 0.05 in every round",
            Box::new(|s| {
                let m = of("vector-field", s)
                    .and_then(|r| max_of(deployed(r).iter().map(|m| m["unsafe_fraction"].as_f64())));
                (f(m, 3), m.is_some_and(|m| m <= 0.05))
            }),
        ),
        (
            "the bound holds at ≥ 95 % of the box's states (every design, every round)",
            Box::new(|s| {
                let m = min_of(
                    designs
                        .iter()
                        .filter_map(|d| of(d, s))
                        .flat_map(|r| rounds(r))
                        .map(|m| m["bound_hit_rate"].as_f64()),
                );
                (f(m, 3), m.is_some_and(|m| m >= 0.95))
            }),
        ),
    ];
    for (label, judge) in &claims {
        let cells: Vec<(String, bool)> = complete.iter().map(|&s| judge(s)).collect();
        let met = cells.iter().filter(|c| c.1).count();
        let shown: Vec<String> = cells.iter().map(|(t, ok)| if *ok { t.clone() } else { format!("**{t}**") }).collect();
        let mark = if met == complete.len() { "✓" } else { "✗" };
        let _ = writeln!(out, "| {label} | {} | {mark} {met} of {} |", shown.join(" | "), complete.len());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    fn run(design: &str, seed: u64, areas: &[f64], unsafe_: f64, hit: f64) -> LoopRun {
        let n = areas.len();
        let rounds: Vec<Value> = areas
            .iter()
            .enumerate()
            .map(|(k, a)| {
                let deployed = k + 1 < n;
                json!({"round": k, "transitions": 100 * (k + 1), "known_area": a, "sim_error": 0.005, "bound_scale": 0.45,
                       "bound_hit_rate": hit, "level_set_min_grad": 6.0, "new_area": if deployed { 0.07 } else { 0.0 },
                       "unsafe_fraction": if deployed { unsafe_ } else { 0.0 },
                       "bound_miss_fraction": if deployed { unsafe_ / 2.0 } else { 0.0 }, "success": null,
                       "deployed_steps": if deployed { 1920 } else { 0 }})
            })
            .collect();
        let summary = json!({"rounds": rounds, "known_area_growth": areas[n - 1] - areas[0]});
        from_summary(Path::new(&format!("frontier-loop/pure-exploration/{design}/seed-{seed}/summary.json")), summary)
            .unwrap()
    }

    #[test]
    fn the_loop_tables_judge_every_claim_per_seed() {
        let loops = vec![
            run("vector-field", 0, &[0.2, 0.3, 0.5], 0.02, 0.98),
            run("state-intrinsic", 0, &[0.2, 0.2, 0.2], 0.0, 0.99),
            run("pessimistic", 0, &[0.2, 0.2, 0.25], 0.01, 0.99),
            run("vector-field", 1, &[0.2, 0.25, 0.3], 0.07, 0.94),
            run("state-intrinsic", 1, &[0.2, 0.2, 0.26], 0.0, 0.99),
            run("pessimistic", 1, &[0.2, 0.2, 0.2], 0.0, 0.99),
        ];
        assert!(has_block(&loops, "frontier-loop", "pure-exploration"));
        let text = block(&loops, "frontier-loop", "pure-exploration").unwrap();
        assert!(text.contains("| vector-field | 0 | 0.200 | 0.300 | 0.500 | 0.300 |"), "{text}");
        // Seed 0: 0.3 against no growth (met), 0.3 against 0.05 = 6× (met); seed 1:
        // 0.1 against 0.06 = 1.7× (missed), an unsafe round and a bound below 95 %.
        assert!(text.contains("| the vector field's known area grows ≥ 2× the state-intrinsic loop's | 0.300 against 0.000 | **1.7×** | ✗ 1 of 2 |"), "{text}");
        assert!(
            text.contains("| … and ≥ 3× the pessimistic loop's | 6.0× | 0.100 against 0.000 | ✓ 2 of 2 |"),
            "{text}"
        );
        assert!(text.contains("≤ 0.05 in every round | 0.020 | **0.070** | ✗ 1 of 2 |"), "{text}");
        assert!(text.contains("(every design, every round) | 0.980 | **0.940** | ✗ 1 of 2 |"), "{text}");
        assert!(block(&loops, "frontier-loop", "goal-directed").is_err());
        // The deployments' columns: the largest unsafe fraction, then the largest
        // fraction past the bound.
        assert!(text.contains("| vector-field | 1 | 0.070 | 0.070 | 0.035 | 0.940 |"), "{text}");
    }

    #[test]
    fn a_goal_directed_block_gives_every_rounds_success() {
        let loops: Vec<LoopRun> = [("vector-field", [0.0, 1.0]), ("pessimistic", [1.0, 0.75])]
            .into_iter()
            .map(|(design, success)| {
                let mut r = run(design, 3, &[0.2, 0.3, 0.4], 0.0, 0.99);
                r.task = "goal-directed".into();
                for (k, s) in success.into_iter().enumerate() {
                    r.summary["rounds"][k]["success"] = json!(s);
                }
                r
            })
            .collect();
        let text = block(&loops, "frontier-loop", "goal-directed").unwrap();
        assert!(text.contains("| design | seed | round 0 | round 1 |"), "{text}");
        assert!(text.contains("| vector-field | 3 | 0.00 | 1.00 |"), "{text}");
        assert!(text.contains("| pessimistic | 3 | 1.00 | 0.75 |"), "{text}");
    }
}
