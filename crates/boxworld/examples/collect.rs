//! Collects an offline dataset on the "real" dynamics with a cautious behaviour
//! policy, a random walk that stays in the start region and a corridor along the
//! bottom edge, and writes it as a transition CSV file (format: the crate's
//! `Transitions`).
//!
//! ```sh
//! cargo run --release -p frontier-boxworld --example collect                    # transitions.csv: 64 environments × 300 steps, seed 0
//! cargo run --release -p frontier-boxworld --example collect -- d0.csv 1000 7 --force
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use boxworld::{Batch, BoxWorldConfig, Dynamics, Rect, RegionWalk};
use oracle::OracleConfig;
use shaping::ShapingConfig;

/// Environments stepped together.
const ENVS: usize = 64;

fn main() -> ExitCode {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let force = args.iter().any(|a| a == "--force");
    args.retain(|a| a != "--force");
    let usage = "usage: collect [OUT.csv [STEPS [SEED]]] [--force]";
    let out = PathBuf::from(args.first().map_or("transitions.csv", String::as_str));
    let number = |i: usize, name: &str, default: u64| match args.get(i) {
        None => Ok(default),
        Some(a) => a.parse::<u64>().map_err(|_| format!("{name} must be a whole number, got {a:?}")),
    };
    let (steps, seed) = match (number(1, "STEPS", 300), number(2, "SEED", 0)) {
        (Ok(s), Ok(k)) if s > 0 => (s as usize, k),
        (Ok(_), Ok(_)) => return fail("STEPS must be at least 1", usage),
        (Err(e), _) | (_, Err(e)) => return fail(&e, usage),
    };
    if out.exists() && !force {
        return fail(&format!("{} exists; pass --force to replace it", out.display()), usage);
    }
    let config = BoxWorldConfig { dynamics: Dynamics::Real, ..Default::default() };
    let limit = config.action_limit;
    let oracle = OracleConfig::pure_exploration().build().expect("the built-in layout is valid");
    let reward = ShapingConfig::None.build(2).expect("no shaping");
    let mut batch = Batch::new(config, oracle, reward, ENVS, seed).expect("a valid batch");
    // The start region and a corridor along the bottom edge, away from the bump.
    let region = vec![Rect { lo: [0.02, 0.02], hi: [0.25, 0.25] }, Rect { lo: [0.2, 0.02], hi: [0.9, 0.12] }];
    let mut walk = RegionWalk::new(region, limit, seed).expect("a valid region");
    let data = match walk.collect(&mut batch, steps) {
        Ok(d) => d,
        Err(e) => return fail(&e.to_string(), usage),
    };
    let inside = data.next_states().chunks_exact(2).filter(|p| walk.contains(glam::Vec2::new(p[0], p[1]))).count();
    if let Err(e) = data.save(&out) {
        return fail(&e.to_string(), usage);
    }
    println!(
        "{} transitions ({ENVS} environments × {steps} steps, seed {seed}, real dynamics) → {}; {:.1} % of them ended inside the region",
        data.len(),
        out.display(),
        100.0 * inside as f64 / data.len() as f64
    );
    ExitCode::SUCCESS
}

fn fail(message: &str, usage: &str) -> ExitCode {
    eprintln!("error: {message}\n{usage}");
    ExitCode::FAILURE
}
