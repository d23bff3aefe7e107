//! The Gaussian-process oracle: its gradient against finite differences, its value
//! against the GP posterior computed densely, the inducing set's bound, monotone
//! in the data, and bad hyperparameters refused by name.

use glam::Vec2;
use oracle::{GpConfig, GpOracle, LevelSetGrid, Oracle, OracleError, extract_level_set};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// `n` states uniform in the disc of radius `r` around (0.5, 0.5), seeded.
fn disc(n: usize, r: f32, seed: u64) -> Vec<f32> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut out = Vec::with_capacity(2 * n);
    while out.len() < 2 * n {
        let (x, y) = (rng.random_range(-r..r), rng.random_range(-r..r));
        if x * x + y * y <= r * r {
            out.extend([0.5 + x, 0.5 + y]);
        }
    }
    out
}

fn fitted() -> GpOracle {
    GpOracle::fit(GpConfig::default(), 2, &disc(2000, 0.2, 1)).unwrap()
}

proptest! {
    #[test]
    fn the_gradient_matches_central_differences(x in 0.0_f32..1.0, y in 0.0_f32..1.0) {
        let gp = fitted();
        let (u, g) = gp.value_grad_2d(Vec2::new(x, y));
        prop_assert!((u - gp.value(&[x, y])).abs() < 1e-6);
        // U is sharply curved near the data (a square root of a small variance):
        // the difference needs a small step, and f32 values allow it.
        let h = 1e-4_f32;
        let fd = |dx: f32, dy: f32| {
            (f64::from(gp.value(&[x + dx, y + dy])) - f64::from(gp.value(&[x - dx, y - dy]))) / (2.0 * f64::from(h))
        };
        let (fx, fy) = (fd(h, 0.0), fd(0.0, h));
        let scale = 1.0 + g.length();
        prop_assert!((f64::from(g.x) - fx).abs() < 5e-3 * f64::from(scale), "∂x {} vs {fx}", g.x);
        prop_assert!((f64::from(g.y) - fy).abs() < 5e-3 * f64::from(scale), "∂y {} vs {fy}", g.y);
    }
}

/// The posterior standard deviation from the definition: a dense solve of
/// `(K + σ_n² I) α = k_s` over the inducing points.
fn dense_std(gp: &GpOracle, s: [f64; 2]) -> f64 {
    let c = gp.config();
    let (sf2, l2, sn2) =
        (f64::from(c.prior_std).powi(2), f64::from(c.length_scale).powi(2), f64::from(c.noise_std).powi(2));
    let z: Vec<[f64; 2]> =
        (0..gp.inducing()).map(|i| gp.inducing_point(i)).map(|p| [f64::from(p[0]), f64::from(p[1])]).collect();
    let k = |a: [f64; 2], b: [f64; 2]| sf2 * (-((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)) / (2.0 * l2)).exp();
    let m = z.len();
    // Gaussian elimination with partial pivoting on [K + σ_n² I | k_s].
    let mut a: Vec<Vec<f64>> = (0..m)
        .map(|i| {
            let mut row: Vec<f64> = (0..m).map(|j| k(z[i], z[j]) + if i == j { sn2 } else { 0.0 }).collect();
            row.push(k(z[i], s));
            row
        })
        .collect();
    for col in 0..m {
        let p = (col..m).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs())).unwrap();
        a.swap(col, p);
        for r in 0..m {
            if r != col {
                let f = a[r][col] / a[col][col];
                let pivot = a[col].clone();
                for (x, y) in a[r].iter_mut().zip(pivot) {
                    *x -= f * y;
                }
            }
        }
    }
    let quad: f64 = (0..m).map(|i| k(z[i], s) * a[i][m] / a[i][i]).sum();
    (sf2 - quad).max(0.0).sqrt()
}

#[test]
fn the_value_is_the_gp_posterior_standard_deviation() {
    let gp = GpOracle::fit(GpConfig { max_inducing: 20, ..GpConfig::default() }, 2, &disc(500, 0.2, 2)).unwrap();
    assert_eq!(gp.inducing(), 20);
    for s in [[0.5, 0.5], [0.62, 0.41], [0.75, 0.5], [0.9, 0.9], [0.3, 0.66]] {
        let ours = f64::from(gp.value(&[s[0] as f32, s[1] as f32]));
        let dense = dense_std(&gp, s);
        assert!((ours - dense).abs() < 1e-4, "at {s:?}: {ours} vs {dense}");
    }
}

#[test]
fn high_far_from_the_data_low_inside_and_a_level_set_around_it() {
    let gp = fitted();
    assert!(gp.value(&[0.5, 0.5]) < 0.15, "inside the data: {}", gp.value(&[0.5, 0.5]));
    assert!(gp.value(&[0.95, 0.05]) > 0.99, "far from it: {}", gp.value(&[0.95, 0.05]));
    assert_eq!(gp.scale(), 1.0);
    // The known region's edge, U = 0.5, is one closed curve around the disc.
    let curves = extract_level_set(&gp, 0.5, &LevelSetGrid::unit_square(128)).unwrap();
    assert_eq!(curves.len(), 1);
    assert!(curves[0].closed);
    let radius = curves[0].length() / std::f32::consts::TAU;
    assert!((0.2..0.3).contains(&radius), "radius {radius}");
}

#[test]
fn the_inducing_set_is_bounded_and_more_data_never_raises_u() {
    let all = disc(20_000, 0.3, 3);
    let big = GpOracle::fit(GpConfig { max_inducing: 32, ..GpConfig::default() }, 2, &all).unwrap();
    assert_eq!(big.inducing(), 32, "the cost of a query stays fixed as the data grow");
    // Without the bound, the points the data need (at this length scale) and no more.
    let unbounded = GpOracle::fit(GpConfig { max_inducing: 512, ..GpConfig::default() }, 2, &all).unwrap();
    assert!((40..200).contains(&unbounded.inducing()), "{} inducing points", unbounded.inducing());
    // A dataset that extends another: the oracle is nowhere higher.
    let small = GpOracle::fit(GpConfig { max_inducing: 256, ..GpConfig::default() }, 2, &all[..400]).unwrap();
    let more = GpOracle::fit(GpConfig { max_inducing: 256, ..GpConfig::default() }, 2, &all[..4000]).unwrap();
    assert!(more.inducing() >= small.inducing());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    for _ in 0..500 {
        let s = [rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)];
        assert!(more.value(&s) <= small.value(&s) + 1e-5, "at {s:?}: {} > {}", more.value(&s), small.value(&s));
    }
    // Points already explained are not kept: a dataset of one state repeated.
    let same = GpOracle::fit(GpConfig::default(), 2, &[0.3_f32, 0.3].repeat(1000)).unwrap();
    assert_eq!(same.inducing(), 1);
}

#[test]
fn bad_hyperparameters_and_data_are_refused_by_name() {
    let field = |e: OracleError| match e {
        OracleError::InvalidField { field, .. } => field,
        other => panic!("{other}"),
    };
    let fit = |c: GpConfig, d: usize, s: &[f32]| GpOracle::fit(c, d, s).map(drop).unwrap_err();
    let ok = GpConfig::default();
    assert_eq!(field(fit(GpConfig { length_scale: 0.0, ..ok }, 2, &[0.5, 0.5])), "length_scale");
    assert_eq!(field(fit(GpConfig { prior_std: f32::NAN, ..ok }, 2, &[0.5, 0.5])), "prior_std");
    assert_eq!(field(fit(GpConfig { noise_std: -1.0, ..ok }, 2, &[0.5, 0.5])), "noise_std");
    assert_eq!(field(fit(GpConfig { max_inducing: 0, ..ok }, 2, &[0.5, 0.5])), "max_inducing");
    assert_eq!(field(fit(GpConfig { max_inducing: 10_000, ..ok }, 2, &[0.5, 0.5])), "max_inducing");
    assert_eq!(field(fit(GpConfig { min_variance: 1.0, ..ok }, 2, &[0.5, 0.5])), "min_variance");
    assert_eq!(field(fit(ok, 0, &[])), "d");
    assert_eq!(field(fit(ok, 2, &[0.5, f32::INFINITY])), "states[1]");
    assert!(matches!(fit(ok, 2, &[0.5, 0.5, 0.5]), OracleError::BufferLength { .. }));
    let parsed: GpConfig = serde_json::from_str(r#"{"length_scale": 0.1}"#).unwrap();
    assert_eq!(parsed, GpConfig { length_scale: 0.1, ..GpConfig::default() });
    assert!(serde_json::from_str::<GpConfig>(r#"{"lengthscale": 0.1}"#).is_err());
}

#[test]
fn calibration_finds_the_smallest_scale_that_holds_on_the_asked_fraction() {
    let gp = fitted();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    let states: Vec<f32> = (0..2000).map(|_| rng.random_range(0.0..1.0)).collect();
    // Residuals that are 0.3·U times a factor uniform in [0, 1]: a scale of 0.3
    // holds everywhere, 0.3·0.9 on about 90 % of the pairs.
    let residuals: Vec<f32> =
        states.chunks_exact(2).map(|s| 0.3 * gp.value(s) * rng.random_range(0.0_f32..1.0)).collect();
    let (c, held) = oracle::calibrate(&gp, &states, &residuals, 0.9).unwrap();
    assert!((c - 0.27).abs() < 0.01, "scale {c}");
    assert!((0.9..0.91).contains(&held), "held on {held}");
    let (c_all, held_all) = oracle::calibrate(&gp, &states, &residuals, 1.0).unwrap();
    assert!(c_all <= 0.3 && c_all > 0.29 && held_all == 1.0, "{c_all} {held_all}");
    // Bad input names its argument.
    let e = |r: Result<(f32, f32), OracleError>| r.unwrap_err().to_string();
    assert!(e(oracle::calibrate(&gp, &states, &residuals[1..], 0.9)).contains("residuals"));
    assert!(e(oracle::calibrate(&gp, &states, &residuals, 0.0)).contains("coverage"));
    assert!(e(oracle::calibrate(&gp, &[], &[], 0.9)).contains("states"));
    let mut neg = residuals.clone();
    neg[5] = -1.0;
    assert!(e(oracle::calibrate(&gp, &states, &neg, 0.9)).contains("residuals[5]"));
}
