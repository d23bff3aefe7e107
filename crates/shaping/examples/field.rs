//! What each reward design pays for walking a circle around the pure-exploration
//! bump, once counter-clockwise and once clockwise: on the level set `U = U_mid`,
//! inside it (towards the unknown) and outside it.
//!
//! The rotational term pays for the walk along the level set in one direction and
//! charges the same amount in the other, and it pays most on the level set itself.
//! On a circle, where `U` is constant, the alignment term is almost zero: it pulls
//! onto the level set but does not pay for staying there. The state-intrinsic
//! baseline pays for high `U` whichever way the agent goes.
//!
//! ```sh
//! cargo run --release -p frontier-shaping --example field
//! ```

use glam::Vec2;
use oracle::{LevelSetGrid, OracleConfig, extract_level_set};
use shaping::ShapingConfig;

/// Steps per lap: each about 0.037 long on the level set (the box world's actions
/// move at most 0.1 per axis).
const STEPS: usize = 24;

fn main() {
    let u = OracleConfig::pure_exploration().build().expect("the built-in layout is valid");
    let u_mid = 0.5;
    let level_set = extract_level_set(&u, u_mid, &LevelSetGrid::unit_square(512)).expect("a 2-D oracle");
    let loop_ = &level_set[0];
    let radius = loop_.length() / std::f32::consts::TAU;
    println!(
        "The level set U = {u_mid} of the bump at (0.5, 0.5), σ = 0.12, is a loop of length {:.4} (radius {radius:.4}).",
        loop_.length()
    );
    println!("One lap of {STEPS} steps around (0.5, 0.5) per row; rewards per step, mean over the lap:\n");
    println!(
        "{:<16} {:>7} {:>6} {:>6}  {:>10} {:>10} {:>10} {:>10}",
        "design", "radius", "U", "dir", "alignment", "rotation", "total", "lap total"
    );
    let designs =
        [("vector field", ShapingConfig::vector_field()), ("state-intrinsic", ShapingConfig::state_intrinsic())];
    for (name, config) in designs {
        let reward = config.build(2).expect("the built-in designs are valid");
        for r in [0.11, radius, 0.17] {
            for (dir, sign) in [("ccw", 1.0_f32), ("cw", -1.0)] {
                let (states, next) = lap(Vec2::splat(0.5), r, sign);
                let (mut first, mut second) = (vec![0.0; STEPS], vec![0.0; STEPS]);
                reward.fill_terms(&u, &states, &next, &mut first, &mut second).expect("matching lengths");
                let mut total = vec![0.0; STEPS];
                reward.fill(&u, &states, &next, &mut total).expect("matching lengths");
                let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
                // The baseline has neither term: it pays U(s') and charges the unsafe penalty.
                let (a, b) = if name == "vector field" { (mean(&first), mean(&second)) } else { (f32::NAN, f32::NAN) };
                let u_r = oracle::Oracle::value(&u, &[0.5 + r, 0.5]);
                println!(
                    "{name:<16} {r:>7.4} {u_r:>6.3} {dir:>6}  {} {} {:>+10.4} {:>+10.4}",
                    cell(a),
                    cell(b),
                    mean(&total),
                    total.iter().sum::<f32>()
                );
            }
        }
    }
}

/// The `STEPS` transitions of one lap of radius `r` around `center`, as flat
/// `[x0, y0, x1, y1, …]` states and next states; `sign` +1 is counter-clockwise.
fn lap(center: Vec2, r: f32, sign: f32) -> (Vec<f32>, Vec<f32>) {
    let at = |k: usize| {
        let phi = sign * std::f32::consts::TAU * k as f32 / STEPS as f32;
        center + r * Vec2::new(phi.cos(), phi.sin())
    };
    let flat = |offset: usize| (0..STEPS).flat_map(|k| at(k + offset).to_array()).collect::<Vec<f32>>();
    (flat(0), flat(1))
}

fn cell(x: f32) -> String {
    if x.is_nan() { format!("{:>10}", "—") } else { format!("{x:>+10.4}") }
}
