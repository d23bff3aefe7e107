//! Property tests of the oracles: analytic derivatives against finite differences,
//! batched against scalar evaluation, and the level set against the analytic circle.

// Index loops over axes mirror the formulas they check.
#![allow(clippy::needless_range_loop)]

use glam::Vec2;
use oracle::{AnyOracle, LevelSetGrid, Oracle, OracleConfig, extract_level_set, strategies};
use proptest::prelude::*;

/// A sum of one to four bumps in 1 to 5 dimensions, each with its center in
/// `[0, 1]^d`, and a state near them.
fn oracle_and_state() -> impl Strategy<Value = (AnyOracle, Vec<f32>)> {
    (1_usize..=5).prop_flat_map(|d| {
        let bump = strategies::bump(d, 0.0..1.0, 0.05..0.4, 0.2..3.0);
        (strategies::sum_of_bumps(bump, 1..=4), prop::collection::vec(-0.2_f32..1.2, d))
    })
}

/// Central difference of `f` along axis `i` with step `h`, in f64 from f32 values.
fn central(f: impl Fn(&[f32]) -> f32, s: &[f32], i: usize, h: f32) -> f32 {
    let (mut p, mut m) = (s.to_vec(), s.to_vec());
    p[i] += h;
    m[i] -= h;
    ((f64::from(f(&p)) - f64::from(f(&m))) / (f64::from(p[i]) - f64::from(m[i]))) as f32
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn gradient_matches_central_differences((u, s) in oracle_and_state()) {
        let d = u.dim();
        let mut grad = vec![0.0; d];
        let value = u.value_grad(&s, &mut grad);
        prop_assert!((value - u.value(&s)).abs() <= 1e-6 * value.abs().max(1.0));
        let bounds = u.curvature_bounds().unwrap();
        for i in 0..d {
            let fd = central(|x| u.value(x), &s, i, 1e-3);
            // f32 rounding of U (~1e-7·A/h) plus the O(h²) truncation error.
            let tol = 2e-3 * bounds.grad_sup.max(1.0);
            prop_assert!((grad[i] - fd).abs() <= tol, "axis {i}: analytic {} vs fd {fd}", grad[i]);
            prop_assert!(grad[i].abs() <= bounds.grad_sup * 1.0001);
        }
    }

    #[test]
    fn hessian_matches_central_differences_of_the_gradient((u, s) in oracle_and_state()) {
        let d = u.dim();
        let mut hess = vec![0.0; d * d];
        prop_assert!(u.hessian(&s, &mut hess));
        let bounds = u.curvature_bounds().unwrap();
        for i in 0..d {
            for j in 0..d {
                prop_assert!((hess[i * d + j] - hess[j * d + i]).abs() <= 1e-4 * bounds.hessian_sup, "Hessian not symmetric");
                let fd = central(|x| { let mut g = vec![0.0; d]; u.value_grad(x, &mut g); g[j] }, &s, i, 1e-3);
                let tol = 2e-3 * bounds.hessian_sup.max(1.0);
                prop_assert!((hess[i * d + j] - fd).abs() <= tol, "({i},{j}): analytic {} vs fd {fd}", hess[i * d + j]);
            }
        }
    }

    #[test]
    fn fast_2d_path_and_batches_agree_with_scalar_calls(
        u in strategies::sum_of_bumps(strategies::bump(2, 0.0..1.0, 0.05..0.4, 0.2..3.0), 1..=3),
        states in prop::collection::vec(-0.2_f32..1.2, 2..400),
    ) {
        let states = &states[..states.len() / 2 * 2];
        let n = states.len() / 2;
        let (mut values, mut grads, mut only_values) = (vec![0.0; n], vec![0.0; 2 * n], vec![0.0; n]);
        u.value_grad_batch(states, &mut values, &mut grads).unwrap();
        u.value_batch(states, &mut only_values).unwrap();
        // The structure-of-arrays chunk kernels give bit-identical numbers.
        let (mut cu, mut cgx, mut cgy, mut cv) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        u.value_grad_2d_chunk(states, &mut cu, &mut cgx, &mut cgy);
        u.value_2d_chunk(states, &mut cv);
        for k in 0..n {
            let (v, g) = u.value_grad_2d(Vec2::new(states[2 * k], states[2 * k + 1]));
            prop_assert_eq!((v, g.x, g.y, v), (cu[k], cgx[k], cgy[k], cv[k]));
        }
        for k in 0..n {
            let s = &states[2 * k..2 * k + 2];
            let mut g = [0.0; 2];
            let v = u.value_grad(s, &mut g);
            let (v2, g2) = u.value_grad_2d(Vec2::new(s[0], s[1]));
            prop_assert!((v - values[k]).abs() <= 1e-6 && (v - only_values[k]).abs() <= 1e-6 && (v - v2).abs() <= 1e-6);
            for i in 0..2 {
                prop_assert!((g[i] - grads[2 * k + i]).abs() <= 1e-4 && (g[i] - g2[i]).abs() <= 1e-4);
            }
        }
    }

    #[test]
    fn level_set_of_one_bump_is_the_analytic_circle(
        cx in 0.3_f32..0.7, cy in 0.3_f32..0.7, sigma in 0.05_f32..0.12, level in 0.2_f32..0.8,
    ) {
        let u = OracleConfig::Gaussian { center: vec![cx, cy], sigma, amplitude: 1.0 }.build().unwrap();
        let AnyOracle::Gaussian(b) = &u else { unreachable!() };
        let radius = b.level_set_radius(level).unwrap();
        let curves = extract_level_set(&u, level, &LevelSetGrid::unit_square(200)).unwrap();
        prop_assert_eq!(curves.len(), 1);
        prop_assert!(curves[0].closed);
        let c = Vec2::new(cx, cy);
        for p in &curves[0].points {
            prop_assert!((p.distance(c) - radius).abs() < 2e-3, "point {p} at {} from center, radius {radius}", p.distance(c));
        }
        let samples = curves[0].resample(64);
        prop_assert_eq!(samples.len(), 64);
        let spacing = curves[0].length() / 64.0;
        for k in 0..64 {
            let gap = samples[k].distance(samples[(k + 1) % 64]);
            prop_assert!((gap - spacing).abs() < 0.05 * spacing, "gap {gap} vs spacing {spacing}");
        }
    }
}
