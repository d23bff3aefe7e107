//! From data to a calibrated oracle: collect transitions on the "real" dynamics
//! with a cautious behaviour policy, fit a Gaussian-process oracle `U` to the
//! visited states, calibrate the bound `‖s' − clip(s + a)‖ ≤ c·U(s)` on one
//! held-out half and check how often it holds on the other, and print the known
//! region `U < U_mid` and its edge.
//!
//! ```sh
//! cargo run --release -p frontier-boxworld --example learned_oracle
//! ```

use boxworld::{Batch, BoxWorldConfig, Dynamics, Rect, RegionWalk, Transitions};
use oracle::{GpConfig, GpOracle, LevelSetGrid, Oracle, OracleConfig, calibrate, extract_level_set};
use shaping::ShapingConfig;

/// The fraction of held-out transitions the calibrated bound must cover.
const COVERAGE: f32 = 0.95;

fn collect(seed: u64, steps: usize) -> Transitions {
    let config = BoxWorldConfig { dynamics: Dynamics::Real, ..Default::default() };
    let limit = config.action_limit;
    // The "real" world's noise grows with this bump's U: the learner never sees it.
    let world = OracleConfig::pure_exploration().build().expect("the built-in layout is valid");
    let mut batch =
        Batch::new(config, world, ShapingConfig::None.build(2).expect("no shaping"), 32, seed).expect("a valid batch");
    let region = vec![Rect { lo: [0.02, 0.02], hi: [0.25, 0.25] }, Rect { lo: [0.2, 0.02], hi: [0.9, 0.12] }];
    RegionWalk::new(region, limit, seed)
        .expect("a valid region")
        .collect(&mut batch, steps)
        .expect("positions as observations")
}

/// `‖s' − clip(s + a)‖`: how far the real step ended from the nominal model's.
fn residuals(data: &Transitions) -> Vec<f32> {
    let (s, a, n) = (data.states(), data.actions(), data.next_states());
    (0..data.len())
        .map(|k| {
            let d = |i: usize| n[2 * k + i] - (s[2 * k + i] + a[2 * k + i]).clamp(0.0, 1.0);
            (d(0) * d(0) + d(1) * d(1)).sqrt()
        })
        .collect()
}

fn main() {
    let train = collect(0, 200);
    let (calibration, test) = (collect(1, 50), collect(2, 50));
    let u = GpOracle::fit(GpConfig::default(), 2, train.states()).expect("finite 2-D states");
    println!("fitted on {} transitions: {} inducing points", train.len(), u.inducing());
    let (c, held) = calibrate(&u, calibration.states(), &residuals(&calibration), COVERAGE).expect("matching lengths");
    let test_res = residuals(&test);
    let holds = test.states().chunks_exact(2).zip(&test_res).filter(|(s, r)| **r <= c * u.value(s)).count();
    println!(
        "calibrated on {} held-out transitions: c = {c:.4} (holds on {:.1} %); on {} more it holds on {:.1} %",
        calibration.len(),
        100.0 * held,
        test.len(),
        100.0 * holds as f64 / test.len() as f64
    );
    let u_mid = 0.5;
    let n = 200;
    let known = (0..n * n)
        .filter(|k| u.value(&[((k % n) as f32 + 0.5) / n as f32, ((k / n) as f32 + 0.5) / n as f32]) < u_mid)
        .count();
    println!("known region U < {u_mid}: {:.1} % of the box", 100.0 * known as f64 / (n * n) as f64);
    let edge = extract_level_set(&u, u_mid, &LevelSetGrid::unit_square(128)).expect("a 2-D oracle");
    for (i, c) in edge.iter().enumerate() {
        let kind = if c.closed { "closed loop" } else { "open curve" };
        println!("  its edge #{i}: {kind} of length {:.3}", c.length());
    }
}
