//! The level sets `U = U_mid` of the paper's two oracle layouts, component by
//! component, and the Assumption 1 check (`‖∇U‖ ≥ g0` on the level set) on each.
//! It exits with a failure when a layout has no level set there, a traced point is
//! off the level (`|U − U_mid| > 10⁻³`) or Assumption 1 fails, so that `cargo xtask
//! test`, which runs it at `U_mid = 0.5`, checks the result, not only that it runs.
//!
//! ```sh
//! cargo run --release -p frontier-oracle --example level_set            # U_mid = 0.5
//! cargo run --release -p frontier-oracle --example level_set -- 0.3     # another level
//! ```

use std::process::ExitCode;

use glam::Vec2;
use oracle::{LevelSetGrid, Oracle, OracleConfig, check_regularity, extract_level_set};

/// Cells per axis of the marching-squares grid over the unit square.
const RESOLUTION: usize = 256;
/// The gradient bound checked on the level set.
const G0: f32 = 0.1;

fn main() -> ExitCode {
    let u_mid = match std::env::args().nth(1).map(|a| a.parse::<f32>().map_err(|_| a)) {
        None => 0.5,
        Some(Ok(v)) if v.is_finite() && v > 0.0 && v < 1.0 => v,
        Some(Ok(v)) => {
            return fail(&format!("U_mid must be a number strictly between 0 and 1 (the bumps' range), got {v}"));
        }
        Some(Err(a)) => return fail(&format!("U_mid must be a number strictly between 0 and 1, got {a:?}")),
    };
    let grid = LevelSetGrid::unit_square(RESOLUTION);
    let mut failures = Vec::new();
    for (name, config) in
        [("pure exploration", OracleConfig::pure_exploration()), ("goal-directed", OracleConfig::goal_directed())]
    {
        let u = config.build().expect("the built-in layouts are valid");
        let curves = extract_level_set(&u, u_mid, &grid).expect("a 2-D oracle and a finite level");
        println!("{name}: U = {u_mid} has {} component(s) on a {RESOLUTION}×{RESOLUTION} grid", curves.len());
        if curves.is_empty() {
            failures.push(format!("{name}: no level set U = {u_mid}"));
        }
        for (i, c) in curves.iter().enumerate() {
            let worst = c.points.iter().map(|p| (u.value(&p.to_array()) - u_mid).abs()).fold(0.0_f32, f32::max);
            let shape = if c.closed {
                let centroid = c.points.iter().copied().sum::<Vec2>() / c.points.len() as f32;
                let (r_min, r_max) = c
                    .points
                    .iter()
                    .map(|p| p.distance(centroid))
                    .fold((f32::INFINITY, 0.0_f32), |(lo, hi), r| (lo.min(r), hi.max(r)));
                format!("closed loop around ({:.3}, {:.3}), radius {r_min:.4}–{r_max:.4}", centroid.x, centroid.y)
            } else {
                let (a, b) = (c.points[0], c.points[c.points.len() - 1]);
                format!("open curve from ({:.3}, {:.3}) to ({:.3}, {:.3}) on the box's edge", a.x, a.y, b.x, b.y)
            };
            println!("  #{i}: {shape}, {} points, length {:.4}, |U − U_mid| ≤ {worst:.1e}", c.points.len(), c.length());
            if worst > 1e-3 {
                failures.push(format!("{name}: component #{i} is off the level by {worst:.1e}"));
            }
        }
        match check_regularity(&u, u_mid, G0, &grid) {
            Ok(r) => println!(
                "  Assumption 1 holds: min ‖∇U‖ = {:.3} ≥ {G0} over {} points (at ({:.3}, {:.3}))",
                r.min_grad_norm, r.points_checked, r.at[0], r.at[1]
            ),
            Err(e) => {
                println!("  Assumption 1 fails: {e}");
                failures.push(format!("{name}: Assumption 1 fails"));
            }
        }
    }
    if failures.is_empty() {
        return ExitCode::SUCCESS;
    }
    eprintln!("error: {}", failures.join("; "));
    ExitCode::FAILURE
}

fn fail(message: &str) -> ExitCode {
    eprintln!("error: {message}");
    eprintln!("usage: level_set [U_MID]");
    ExitCode::FAILURE
}
