//! Unit tests with hand-computed numbers, configuration and error cases.

use glam::Vec2;
use oracle::OracleConfig;

use crate::*;

fn bump() -> oracle::AnyOracle {
    OracleConfig::pure_exploration().build().unwrap()
}

/// Radius of the level set U = 0.5 of the pure-exploration bump.
fn radius() -> f32 {
    0.12 * (2.0 * 2.0_f32.ln()).sqrt()
}

#[test]
fn hand_computed_vector_field_rewards() {
    let (u, reward) = (bump(), ShapingConfig::vector_field().build(2).unwrap());
    // On the level set at angle 0: α = 0, β = 1, ∇U = (−g, 0) with g = 0.5·r/σ²,
    // W∇U = (0, g): a step (0, 0.01) earns g·0.01.
    let r = radius();
    let g = 0.5 * r / 0.0144;
    let s = Vec2::new(0.5 + r, 0.5);
    let ccw = reward.reward_2d(&u, s, s + Vec2::new(0.0, 0.01));
    assert!((ccw - g * 0.01).abs() < 1e-5, "{ccw} vs {}", g * 0.01);
    // A radial step on the level set earns nothing (α = 0 there).
    assert!(reward.reward_2d(&u, s, s + Vec2::new(0.01, 0.0)).abs() < 1e-5);

    // At s = (0.3, 0.3): ‖s − c‖² = 0.08, U = e^{−0.08/0.0288}, ∇U = −U·(−0.2, −0.2)/σ².
    let s = Vec2::new(0.3, 0.3);
    let uu = (-0.08_f32 / 0.0288).exp();
    let grad = Vec2::splat(uu * 0.2 / 0.0144);
    let delta = Vec2::new(0.02, -0.01);
    let alpha = (0.5 - uu).tanh();
    let beta = 1.0 - (uu - 0.5).tanh().abs();
    let w_grad = Vec2::new(grad.y, -grad.x);
    let expected = alpha * grad.dot(delta) + beta * w_grad.dot(delta);
    let got = reward.reward_2d(&u, s, s + delta);
    assert!((got - expected).abs() < 1e-6, "{got} vs {expected}");
    let Shaping::VectorField(v) = &reward else { unreachable!() };
    let t = v.terms_2d(uu, grad, 0.0, delta);
    assert!(
        (t.alignment - alpha * grad.dot(delta)).abs() < 1e-6 && (t.rotation - beta * w_grad.dot(delta)).abs() < 1e-6
    );

    // The drawn field is the one the reward pays for: ⟨F(s), Δs⟩ is the reward.
    let f = v.field_2d(uu, grad);
    assert!((f.dot(delta) - expected).abs() < 1e-6, "{} vs {expected}", f.dot(delta));

    // Coefficients scale each term; `reverse` flips the rotation.
    let weighted: ShapingConfig =
        serde_json::from_str(r#"{"kind": "vector_field", "k_align": 2.0, "k_rot": 3.0, "reverse": true}"#).unwrap();
    let Shaping::VectorField(wv) = weighted.build(2).unwrap() else { unreachable!() };
    let tw = wv.terms_2d(uu, grad, 0.0, delta);
    assert!((tw.alignment - 2.0 * t.alignment).abs() < 1e-6 && (tw.rotation + 3.0 * t.rotation).abs() < 1e-6);
}

#[test]
fn potential_difference_alignment_is_minus_the_change_of_psi() {
    let u = bump();
    let config: ShapingConfig =
        serde_json::from_str(r#"{"kind": "vector_field", "alignment": "potential_difference", "k_rot": 0.0}"#).unwrap();
    let reward = config.build(2).unwrap();
    let (s, sn) = (Vec2::new(0.3, 0.4), Vec2::new(0.35, 0.42));
    let (us, un) = (u.value(&s.to_array()), u.value(&sn.to_array()));
    let expected = -((un - 0.5).abs().cosh().ln() - (us - 0.5).abs().cosh().ln());
    assert!((reward.reward_2d(&u, s, sn) - expected).abs() < 1e-6);
    assert!(reward.needs_next_value());
    // Ψ is stable far from the level: log cosh(x) ≈ |x| − ln 2.
    assert!((psi(100.5, 0.5) - (100.0 - std::f32::consts::LN_2)).abs() < 1e-4);
    assert_eq!(psi(0.5, 0.5), 0.0);
    // Both branches agree with f64 log cosh, and tiny differences stay positive.
    for k in 1..=4000 {
        let x = k as f32 * 1e-3;
        let exact = f64::from(x).cosh().ln();
        let err = (f64::from(psi(x, 0.0)) - exact).abs();
        // The series keeps full relative precision; the closed form loses ~1e-7 absolute.
        let tol = if x < 0.25 { 1e-6 * exact } else { 2e-7 + 1e-6 * exact };
        assert!(err <= tol, "x = {x}: error {err}");
    }
    assert!(psi(1.7631277, 1.7632056) > 0.0, "the case proptest found");
}

#[test]
fn hand_computed_baseline_rewards() {
    let reward = ShapingConfig::state_intrinsic().build(2).unwrap();
    let Shaping::StateIntrinsic(b) = &reward else { unreachable!() };
    assert_eq!(b.reward(0.55), 0.55);
    assert_eq!(b.reward(0.6), 0.6); // the boundary U = U_mid + ε is still safe
    assert!((b.reward(0.7) - (0.7 - 10.0)).abs() < 1e-6);
    let u = bump();
    // The next state at the center: U = 1, unsafe.
    let r = reward.reward_2d(&u, Vec2::new(0.45, 0.5), Vec2::new(0.5, 0.5));
    assert!((r - (1.0 - 10.0)).abs() < 1e-6);
    assert_eq!(ShapingConfig::None.build(2).unwrap().reward_2d(&u, Vec2::ZERO, Vec2::ONE), 0.0);
}

#[test]
fn the_pessimistic_reward_penalises_uncertainty_alone() {
    let c: ShapingConfig = serde_json::from_str(r#"{"kind": "pessimistic", "lambda": 2.0}"#).unwrap();
    assert_eq!(c.u_mid(), None);
    let reward = c.build(2).unwrap();
    let u = bump();
    // Only U(s') counts: at the center U = 1.
    assert!((reward.reward_2d(&u, Vec2::new(0.1, 0.1), Vec2::new(0.5, 0.5)) + 2.0).abs() < 1e-6);
    let states = [0.1, 0.2, 0.4, 0.5, 0.9, 0.9];
    let next = [0.12, 0.2, 0.45, 0.5, 0.88, 0.9];
    let mut batched = [0.0; 3];
    reward.fill(&u, &states, &next, &mut batched).unwrap();
    for k in 0..3 {
        let one = reward.reward(&u, &states[2 * k..2 * k + 2], &next[2 * k..2 * k + 2]);
        assert_eq!(batched[k], one);
        assert!((one + 2.0 * u.value(&next[2 * k..2 * k + 2])).abs() < 1e-6);
    }
    assert!(
        serde_json::from_str::<ShapingConfig>(r#"{"kind": "pessimistic", "lambda": -1}"#).unwrap().build(2).is_err()
    );
}

#[test]
fn configs_have_spec_defaults_and_reject_unknown_fields() {
    let c: ShapingConfig = serde_json::from_str(r#"{"kind": "vector_field"}"#).unwrap();
    assert_eq!(c, ShapingConfig::vector_field());
    let Shaping::VectorField(v) = c.build(2).unwrap() else { unreachable!() };
    assert_eq!(v.w, SkewMatrix::planar());
    assert_eq!((v.u_mid, v.k_align, v.k_rot, v.alignment), (0.5, 1.0, 1.0, Alignment::Gradient));
    let c: ShapingConfig = serde_json::from_str(r#"{"kind": "state_intrinsic"}"#).unwrap();
    assert_eq!(c, ShapingConfig::state_intrinsic());
    assert_eq!(c.build(2).unwrap(), Shaping::StateIntrinsic(StateIntrinsic::new(0.5).unwrap()));
    let c: ShapingConfig = serde_json::from_str(r#"{"kind": "none"}"#).unwrap();
    assert_eq!(c.u_mid(), None);
    for bad in [
        r#"{"kind": "vector_field", "k_rott": 1}"#,
        r#"{"kind": "state_intrinsic", "lambda": 1}"#,
        r#"{"kind": "vector_field", "w": {"kind": "plane", "i": 0, "j": 1, "k": 2}}"#,
        r#"{"kind": "curl"}"#,
    ] {
        assert!(serde_json::from_str::<ShapingConfig>(bad).is_err(), "{bad} was accepted");
    }
    let json = serde_json::to_string(&ShapingConfig::vector_field()).unwrap();
    assert_eq!(serde_json::from_str::<ShapingConfig>(&json).unwrap(), ShapingConfig::vector_field());
}

fn build_err(json: &str, d: usize) -> ShapingError {
    serde_json::from_str::<ShapingConfig>(json).unwrap().build(d).unwrap_err()
}

#[test]
fn bad_values_are_errors_that_name_the_field() {
    let field_of = |e: ShapingError| match e {
        ShapingError::InvalidField { field, .. } => field,
        other => panic!("expected an invalid field, got {other:?}"),
    };
    assert_eq!(field_of(build_err(r#"{"kind": "state_intrinsic", "lambda_unsafe": -1}"#, 2)), "lambda_unsafe");
    assert_eq!(field_of(build_err(r#"{"kind": "state_intrinsic", "epsilon": -0.1}"#, 2)), "epsilon");
    assert_eq!(
        field_of(build_err(r#"{"kind": "vector_field", "w": {"kind": "plane", "i": 0, "j": 2}}"#, 2)),
        "w.planes[0]"
    );
    assert_eq!(
        field_of(build_err(r#"{"kind": "vector_field", "w": {"kind": "plane", "i": 1, "j": 1}}"#, 2)),
        "w.planes[0]"
    );
    assert_eq!(field_of(build_err(r#"{"kind": "vector_field"}"#, 3)), "w.d");
    assert_eq!(
        field_of(build_err(r#"{"kind": "vector_field", "w": {"kind": "matrix", "rows": [[0, 1], [-1]]}}"#, 2)),
        "w.rows[1]"
    );
    let e = build_err(r#"{"kind": "vector_field", "w": {"kind": "matrix", "rows": [[0, 1], [1, 0]]}}"#, 2);
    assert_eq!(e, ShapingError::NotSkew { i: 0, j: 1, wij: 1.0, wji: 1.0 });
    assert!(e.to_string().contains("skew-symmetric"), "{e}");
    let e = build_err(r#"{"kind": "vector_field", "w": {"kind": "matrix", "rows": [[0.5, 0], [0, 0]]}}"#, 2);
    assert!(matches!(e, ShapingError::NotSkew { i: 0, j: 0, .. }), "{e:?}");
    let e = build_err(r#"{"kind": "vector_field", "w": {"kind": "matrix", "rows": [[0, 1], [-1, 0]]}}"#, 3);
    assert_eq!(e, ShapingError::Dimension { w: 2, oracle: 3 });
    assert!(
        matches!(VectorField::new(f32::NAN, SkewMatrix::planar()), Err(ShapingError::InvalidField { field, .. }) if field == "u_mid")
    );
    assert!(matches!(
        VectorField::new(0.5, SkewMatrix::planar()).unwrap().with_coefficients(1.0, f32::INFINITY),
        Err(ShapingError::InvalidField { field, .. }) if field == "k_rot"
    ));
}

#[test]
fn skew_builders() {
    assert_eq!(SkewMatrix::block_symplectic(2).unwrap(), SkewMatrix::planar());
    let j4 = SkewMatrix::block_symplectic(4).unwrap();
    assert_eq!((j4.get(0, 2), j4.get(2, 0), j4.get(1, 3), j4.get(0, 1)), (1.0, -1.0, 1.0, 0.0));
    let p = SkewMatrix::planes(3, &[(0, 1, 2.0), (1, 2, -0.5)]).unwrap();
    assert_eq!(p.as_slice(), &[0.0, 2.0, 0.0, -2.0, 0.0, -0.5, 0.0, 0.5, 0.0]);
    assert_eq!(SkewMatrix::random(5, 3).unwrap(), SkewMatrix::random(5, 3).unwrap());
    assert_ne!(SkewMatrix::random(5, 3).unwrap(), SkewMatrix::random(5, 4).unwrap());
    assert_eq!(SkewMatrix::planar().negated().apply_2d(Vec2::X), Vec2::new(0.0, 1.0));
    let mut out = [0.0; 3];
    p.apply(&[1.0, 1.0, 1.0], &mut out);
    assert_eq!(out, [2.0, -2.5, 0.5]);
    assert_eq!(p.bilinear(&[1.0, 1.0, 1.0], &[1.0, 0.0, 0.0]), 2.0);
    assert_eq!(SkewMatrix::from_plane(&[1.0, 0.0], &[0.0, 1.0]).unwrap(), SkewMatrix::planar());
    let w = SkewMatrix::from_plane(&[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0]).unwrap();
    assert_eq!(w, SkewMatrix::plane(3, 1, 2, 1.0).unwrap());
    assert_eq!(plane_bilinear(&[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0], &[0.0, 0.0, 1.0], &[0.0, 1.0, 0.0]), 1.0);
}

#[test]
fn a_rotation_plane_must_be_an_orthonormal_pair() {
    let field = |u: &[f32], v: &[f32]| match SkewMatrix::from_plane(u, v) {
        Err(ShapingError::InvalidField { field, .. }) => field,
        other => panic!("expected a field error, got {other:?}"),
    };
    assert_eq!(field(&[1.0, 0.0], &[0.0, 1.0, 0.0]), "v");
    assert_eq!(field(&[2.0, 0.0], &[0.0, 1.0]), "|u|²");
    assert_eq!(field(&[1.0, 0.0], &[0.0, 0.5]), "|v|²");
    assert_eq!(field(&[1.0, 0.0], &[0.6, 0.8]), "u·v");
    assert_eq!(field(&[f32::NAN, 0.0], &[0.0, 1.0]), "u[0]");
}

#[test]
fn batches_match_single_transitions_and_check_lengths() {
    let u = OracleConfig::goal_directed().build().unwrap();
    let states: Vec<f32> = (0..5000).map(|k| ((k * 37) % 1000) as f32 / 1000.0).collect();
    let next: Vec<f32> = states.iter().enumerate().map(|(k, x)| x + 0.01 * ((k % 7) as f32 - 3.0)).collect();
    for config in [ShapingConfig::vector_field(), ShapingConfig::state_intrinsic(), ShapingConfig::None] {
        let reward = config.build(2).unwrap();
        let mut out = vec![f32::NAN; 2500];
        reward.fill(&u, &states, &next, &mut out).unwrap();
        let (mut first, mut second) = (vec![0.0; 2500], vec![0.0; 2500]);
        reward.fill_terms(&u, &states, &next, &mut first, &mut second).unwrap();
        for k in 0..2500 {
            let (s, sn) = (&states[2 * k..2 * k + 2], &next[2 * k..2 * k + 2]);
            let one = reward.reward_2d(&u, Vec2::new(s[0], s[1]), Vec2::new(sn[0], sn[1]));
            assert_eq!(out[k], one);
            // The generic d-dimensional path agrees with the 2-D fast path.
            assert!((reward.reward(&u, s, sn) - one).abs() <= 1e-5 * one.abs().max(1.0));
            assert!((first[k] + second[k] - one).abs() <= 1e-5 * one.abs().max(1.0));
        }
        let mut short = vec![0.0; 2499];
        assert!(matches!(
            reward.fill(&u, &states, &next, &mut short),
            Err(ShapingError::Oracle(oracle::OracleError::BufferLength { argument: "rewards", .. }))
        ));
        assert!(matches!(
            reward.fill(&u, &states, &next[1..], &mut out),
            Err(ShapingError::Oracle(oracle::OracleError::BufferLength { argument: "next_states", .. }))
        ));
        assert!(matches!(
            reward.fill(&u, &states[1..], &next[1..], &mut out),
            Err(ShapingError::Oracle(oracle::OracleError::BufferLength { argument: "states", .. }))
        ));
        reward.fill(&u, &[], &[], &mut []).unwrap();
    }
    // W of the wrong size for the oracle.
    let u3 = OracleConfig::Gaussian { center: vec![0.5; 3], sigma: 0.1, amplitude: 1.0 }.build().unwrap();
    let reward = ShapingConfig::vector_field().build(2).unwrap();
    assert_eq!(reward.fill(&u3, &[0.0; 3], &[0.0; 3], &mut [0.0]), Err(ShapingError::Dimension { w: 2, oracle: 3 }));
}

#[test]
fn batches_in_higher_dimensions() {
    let u = OracleConfig::Gaussian { center: vec![0.5; 4], sigma: 0.2, amplitude: 1.0 }.build().unwrap();
    let reward = ShapingConfig::vector_field().build(4).unwrap();
    let states: Vec<f32> = (0..4000).map(|k| ((k * 13) % 100) as f32 / 100.0).collect();
    let next: Vec<f32> = states.iter().map(|x| x + 0.01).collect();
    let mut out = vec![0.0; 1000];
    reward.fill(&u, &states, &next, &mut out).unwrap();
    for k in [0, 17, 999] {
        assert_eq!(out[k], reward.reward(&u, &states[4 * k..4 * k + 4], &next[4 * k..4 * k + 4]));
    }
}

#[test]
fn fast_tanh_matches_libm() {
    let mut worst = 0.0_f64;
    for k in -200_000..=200_000 {
        let x = k as f32 * 1e-4; // [-20, 20]
        let (t, c) = vector_field::tanh_abs_and_complement(x);
        let exact = f64::from(x).tanh().abs();
        worst = worst.max((f64::from(t) - exact).abs()).max((f64::from(c) - (1.0 - exact)).abs());
        assert!((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&c));
        if x != 0.0 && x.abs() < 0.0625 {
            assert!(((f64::from(t) - exact) / exact).abs() < 1e-6, "relative error at {x}");
        }
    }
    assert!(worst < 2e-7, "worst absolute error {worst}");
    assert_eq!(alpha(0.5, 0.5), 0.0);
    assert_eq!(beta(0.5, 0.5), 1.0);
    assert!(alpha(0.5 - 1e-9, 0.5) >= 0.0);
}
