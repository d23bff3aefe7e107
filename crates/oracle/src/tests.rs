//! Unit tests: configuration, validation errors, level-set topology, Assumption 1.

use glam::Vec2;

use crate::*;

#[test]
fn configs_parse_with_defaults_and_reject_unknown_fields() {
    let c: OracleConfig = serde_json::from_str(r#"{"kind": "gaussian", "center": [0.5, 0.5], "sigma": 0.12}"#).unwrap();
    assert_eq!(c, OracleConfig::pure_exploration());
    let c: OracleConfig = serde_json::from_str(
        r#"{"kind": "sum_of_bumps", "bumps": [
            {"center": [0.5, 0.5], "sigma": 0.08}, {"center": [0.2, 0.8], "sigma": 0.08}, {"center": [0.8, 0.2], "sigma": 0.08}]}"#,
    )
    .unwrap();
    assert_eq!(c, OracleConfig::goal_directed());
    let err =
        serde_json::from_str::<OracleConfig>(r#"{"kind": "gaussian", "center": [0.5, 0.5], "sigma": 0.1, "sgima": 1}"#)
            .unwrap_err();
    assert!(err.to_string().contains("sgima"), "{err}");
    let err = serde_json::from_str::<OracleConfig>(
        r#"{"kind": "sum_of_bumps", "bumps": [{"center": [0.5], "sigma": 0.1, "amp": 1}]}"#,
    )
    .unwrap_err();
    assert!(err.to_string().contains("amp"), "{err}");
    let err = serde_json::from_str::<OracleConfig>(r#"{"kind": "rnd"}"#).unwrap_err();
    assert!(err.to_string().contains("rnd"), "{err}");
    // Round trip.
    let json = serde_json::to_string(&OracleConfig::goal_directed()).unwrap();
    assert_eq!(serde_json::from_str::<OracleConfig>(&json).unwrap(), OracleConfig::goal_directed());
}

fn invalid_field(config: OracleConfig) -> String {
    match config.build() {
        Err(OracleError::InvalidField { field, .. }) => field,
        other => panic!("expected an invalid field, got {other:?}"),
    }
}

#[test]
fn bad_parameters_are_errors_that_name_the_field() {
    let g = |center: Vec<f32>, sigma: f32, amplitude: f32| OracleConfig::Gaussian { center, sigma, amplitude };
    assert_eq!(invalid_field(g(vec![0.5, 0.5], 0.0, 1.0)), "sigma");
    assert_eq!(invalid_field(g(vec![0.5, 0.5], -0.1, 1.0)), "sigma");
    assert_eq!(invalid_field(g(vec![0.5, 0.5], f32::NAN, 1.0)), "sigma");
    assert_eq!(invalid_field(g(vec![0.5, 0.5], 0.1, 0.0)), "amplitude");
    assert_eq!(invalid_field(g(vec![0.5, 0.5], 0.1, f32::INFINITY)), "amplitude");
    assert_eq!(invalid_field(g(vec![0.5, f32::NAN], 0.1, 1.0)), "center[1]");
    assert_eq!(invalid_field(g(vec![], 0.1, 1.0)), "center");
    let bump = |center: Vec<f32>, sigma: f32| BumpConfig { center, sigma, amplitude: 1.0 };
    assert_eq!(invalid_field(OracleConfig::SumOfBumps { bumps: vec![] }), "bumps");
    assert_eq!(
        invalid_field(OracleConfig::SumOfBumps { bumps: vec![bump(vec![0.5, 0.5], 0.1), bump(vec![0.2, 0.2], -1.0)] }),
        "bumps[1].sigma"
    );
    assert_eq!(
        invalid_field(OracleConfig::SumOfBumps {
            bumps: vec![bump(vec![0.5, 0.5], 0.1), bump(vec![0.2, 0.2, 0.2], 0.1)]
        }),
        "bumps[1].center"
    );
    let msg =
        OracleConfig::Gaussian { center: vec![0.5], sigma: -2.0, amplitude: 1.0 }.build().unwrap_err().to_string();
    assert!(msg.contains("`sigma`") && msg.contains("> 0") && msg.contains("-2"), "{msg}");
}

#[test]
fn batched_calls_reject_wrong_lengths() {
    let u = OracleConfig::pure_exploration().build().unwrap();
    let (mut v, mut g) = (vec![0.0; 2], vec![0.0; 4]);
    assert!(matches!(
        u.value_grad_batch(&[0.0; 3], &mut v, &mut g),
        Err(OracleError::BufferLength { argument: "states", .. })
    ));
    assert!(matches!(
        u.value_grad_batch(&[0.0; 4], &mut v[..1], &mut g),
        Err(OracleError::BufferLength { argument: "values", .. })
    ));
    assert!(matches!(
        u.value_grad_batch(&[0.0; 4], &mut v, &mut g[..3]),
        Err(OracleError::BufferLength { argument: "grads", .. })
    ));
    assert!(matches!(u.value_batch(&[0.0; 4], &mut v[..1]), Err(OracleError::BufferLength { argument: "values", .. })));
    // An empty batch is a valid no-op.
    u.value_grad_batch(&[], &mut [], &mut []).unwrap();
}

#[test]
fn known_values_of_the_pure_exploration_bump() {
    let u = OracleConfig::pure_exploration().build().unwrap();
    let r = 0.12 * (2.0 * 2.0_f32.ln()).sqrt();
    let (value, grad) = u.value_grad_2d(Vec2::new(0.5 + r, 0.5));
    assert!((value - 0.5).abs() < 1e-6);
    // ∇U = −U·(s − c)/σ² points back to the center.
    assert!((grad.x + 0.5 * r / 0.0144).abs() < 1e-4 && grad.y.abs() < 1e-6);
    assert_eq!(u.scale(), 1.0);
    let b = u.curvature_bounds().unwrap();
    assert!((b.grad_sup - 1.0 / (0.12 * 1.0_f32.exp().sqrt())).abs() < 1e-4);
    assert!((b.hessian_sup - 1.0 / 0.0144).abs() < 1e-2);
}

#[test]
fn goal_directed_level_set_has_three_loops() {
    let u = OracleConfig::goal_directed().build().unwrap();
    let curves = extract_level_set(&u, 0.5, &LevelSetGrid::unit_square(256)).unwrap();
    assert_eq!(curves.len(), 3);
    let r = 0.08 * (2.0 * 2.0_f32.ln()).sqrt();
    for c in &curves {
        assert!(c.closed);
        assert!((c.length() - std::f32::consts::TAU * r).abs() < 2e-3, "{}", c.length());
    }
}

#[test]
fn a_bump_on_the_wall_gives_an_open_curve_and_two_close_bumps_merge() {
    let edge = OracleConfig::Gaussian { center: vec![0.0, 0.5], sigma: 0.1, amplitude: 1.0 }.build().unwrap();
    let curves = extract_level_set(&edge, 0.5, &LevelSetGrid::unit_square(128)).unwrap();
    assert_eq!(curves.len(), 1);
    assert!(!curves[0].closed);
    // Half a circle, end points on the wall x = 0.
    let r = 0.1 * (2.0 * 2.0_f32.ln()).sqrt();
    assert!((curves[0].length() - std::f32::consts::PI * r).abs() < 2e-3);
    let ends = curves[0].resample(5);
    assert!(ends[0].x.abs() < 1e-6 && ends[4].x.abs() < 1e-6);
    assert!((ends[2].x - r).abs() < 2e-3);

    // Two bumps of σ = 0.1: 2σ apart, U = 2·e^{-1/2} ≈ 1.2 between them, so U = 0.5
    // is one loop around both; 5σ apart, U ≈ 0.09 between them, so two loops.
    let pair = |dx: f32| {
        OracleConfig::SumOfBumps {
            bumps: vec![
                BumpConfig { center: vec![0.5 - dx, 0.5], sigma: 0.1, amplitude: 1.0 },
                BumpConfig { center: vec![0.5 + dx, 0.5], sigma: 0.1, amplitude: 1.0 },
            ],
        }
        .build()
        .unwrap()
    };
    let merged = extract_level_set(&pair(0.1), 0.5, &LevelSetGrid::unit_square(200)).unwrap();
    assert_eq!(merged.len(), 1);
    let apart = extract_level_set(&pair(0.25), 0.5, &LevelSetGrid::unit_square(200)).unwrap();
    assert_eq!(apart.len(), 2);
}

#[test]
fn polyline_geometry() {
    let square = Polyline { points: vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y], closed: true };
    assert_eq!(square.length(), 4.0);
    assert_eq!(square.signed_area(), 1.0);
    assert_eq!(square.reversed().signed_area(), -1.0);
    let pts = square.resample(8);
    let expected = [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.0, 0.5), (1.0, 1.0), (0.5, 1.0), (0.0, 1.0), (0.0, 0.5)];
    for (p, e) in pts.iter().zip(expected) {
        assert!(p.distance(Vec2::from(e)) < 1e-6, "{p} vs {e:?}");
    }
    let open = Polyline { points: vec![Vec2::ZERO, Vec2::X, Vec2::new(1.0, 2.0)], closed: false };
    assert_eq!(open.length(), 3.0);
    let pts = open.resample(4);
    assert_eq!(pts, vec![Vec2::ZERO, Vec2::X, Vec2::new(1.0, 1.0), Vec2::new(1.0, 2.0)]);
    assert!(open.resample(0).is_empty());
    assert_eq!(open.signed_area(), 0.0);
}

#[test]
fn assumption_1_is_checked_on_the_level_set() {
    let u = OracleConfig::pure_exploration().build().unwrap();
    let grid = LevelSetGrid::unit_square(256);
    // On the circle U = 0.5: ‖∇U‖ = 0.5·r/σ² ≈ 4.9.
    let report = check_regularity(&u, 0.5, 1.0, &grid).unwrap();
    assert!((report.min_grad_norm - 4.9).abs() < 0.05, "{report:?}");
    assert!(report.points_checked > 100);
    // Close to the peak the gradient vanishes: not a regular value for g0 = 1.
    assert!(matches!(check_regularity(&u, 0.9999, 1.0, &grid), Err(OracleError::NotRegular { .. })));
    // Above the peak the level set is empty.
    assert!(matches!(check_regularity(&u, 1.5, 1.0, &grid), Err(OracleError::EmptyLevelSet { .. })));
    assert!(
        matches!(check_regularity(&u, 0.5, -1.0, &grid), Err(OracleError::InvalidField { field, .. }) if field == "g0")
    );
    let bad_grid = LevelSetGrid { lo: [0.0, 1.0], hi: [1.0, 1.0], resolution: 10 };
    assert!(
        matches!(check_regularity(&u, 0.5, 1.0, &bad_grid), Err(OracleError::InvalidField { field, .. }) if field == "hi[1]")
    );
}

#[test]
fn assumption_1_in_three_dimensions_by_newton_projection() {
    let u = OracleConfig::Gaussian { center: vec![0.5; 3], sigma: 0.12, amplitude: 1.0 }.build().unwrap();
    let report = check_regularity_sampled(&u, 0.5, 1.0, &[0.0; 3], &[1.0; 3], 200, 7).unwrap();
    assert!((report.min_grad_norm - 4.9).abs() < 0.05, "{report:?}");
    let r: f32 = report.at.iter().map(|x| (x - 0.5) * (x - 0.5)).sum::<f32>().sqrt();
    assert!((r - 0.1413).abs() < 1e-3);
    assert!(matches!(
        check_regularity_sampled(&u, 0.99999, 1.0, &[0.0; 3], &[1.0; 3], 200, 7),
        Err(OracleError::NotRegular { .. })
    ));
    assert!(matches!(
        check_regularity_sampled(&u, 2.0, 1.0, &[0.0; 3], &[1.0; 3], 50, 7),
        Err(OracleError::EmptyLevelSet { .. })
    ));
    assert!(matches!(
        check_regularity_sampled(&u, 0.5, 1.0, &[0.0; 2], &[1.0; 3], 50, 7),
        Err(OracleError::BufferLength { argument: "lo", .. })
    ));
    assert!(matches!(
        extract_level_set(&u, 0.5, &LevelSetGrid::unit_square(10)),
        Err(OracleError::Dimension { expected: 2, got: 3, .. })
    ));
}
