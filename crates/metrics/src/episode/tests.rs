//! The metrics on hand-built trajectories with known answers: a lap traced along
//! the level set, a parked agent, a dash straight into the region, goal episodes.

use glam::Vec2;
use oracle::{AnyOracle, OracleConfig};
use shaping::SkewMatrix;

use super::*;

fn bump() -> AnyOracle {
    OracleConfig::pure_exploration().build().unwrap()
}

fn radius() -> f32 {
    0.12 * (2.0 * 2.0_f32.ln()).sqrt()
}

fn lap(steps: usize, ccw: bool) -> Vec<Vec2> {
    let sign = if ccw { 1.0 } else { -1.0 };
    (0..=steps)
        .map(|k| Vec2::splat(0.5) + Vec2::from_angle(sign * k as f32 / steps as f32 * std::f32::consts::TAU) * radius())
        .collect()
}

#[test]
fn a_lap_along_the_level_set_covers_it_without_parking() {
    let u = bump();
    let m = Metrics::new(&u, 0.5, &SkewMatrix::planar(), MetricsConfig::default()).unwrap();
    assert_eq!(m.level_set_samples().len(), 256);
    // 30 steps a lap: 0.0296 per step, above the parking threshold of 0.02.
    let e = m.episode(&lap(30, true), false);
    assert_eq!((e.transitions, e.band_transitions), (30, 30));
    assert_eq!(e.coverage, 1.0);
    assert_eq!(e.parking_index, Some(0.0));
    assert_eq!(e.unsafe_rate, 0.0);
    // Each step is a chord of 12°: tangential part r·sin 12°, normal part
    // r·(1 − cos 12°) towards the center (along ∇U).
    let theta = std::f64::consts::TAU / 30.0;
    let r = f64::from(radius());
    let (vt, vn) = (e.tangential_speed.unwrap(), e.normal_speed.unwrap());
    assert!((vt - r * theta.sin()).abs() < 2e-4, "tangential {vt}");
    assert!((vn - r * (1.0 - theta.cos())).abs() < 2e-4, "normal {vn}");
    assert_eq!(e.tangential_speed_abs.unwrap(), vt);
    // The other way round: the same speed, negative, still not parked.
    let back = m.episode(&lap(30, false), false);
    // Slower than 0.02 a step along the level set counts as parked.
    assert_eq!(m.episode(&lap(60, true), false).parking_index, Some(1.0));
    assert!((back.tangential_speed.unwrap() + vt).abs() < 2e-4);
    assert_eq!(back.parking_index, Some(0.0));
    assert_eq!(back.coverage, 1.0);
    assert!(!e.reached_goal && e.steps_to_goal.is_none());
}

#[test]
fn a_parked_agent_covers_a_small_arc_and_has_parking_index_one() {
    let u = bump();
    let m = Metrics::new(&u, 0.5, &SkewMatrix::planar(), MetricsConfig::default()).unwrap();
    // On the level set at angle 0, jittering radially by 0.004 (like noise).
    let p = Vec2::new(0.5 + radius(), 0.5);
    let states: Vec<Vec2> = (0..=60).map(|k| if k % 2 == 0 { p } else { p - Vec2::new(0.004, 0.0) }).collect();
    let e = m.episode(&states, false);
    assert_eq!(e.band_transitions, 60);
    assert_eq!(e.parking_index, Some(1.0));
    assert!(e.tangential_speed_abs.unwrap() < 1e-6);
    // Covered: the arc within 0.03 of p, 2·asin(0.03/2r) on each side ≈ 6.8 % of the circle.
    let arc = 2.0 * 2.0 * (0.03 / (2.0 * f64::from(radius()))).asin() / std::f64::consts::TAU;
    assert!((e.coverage - arc).abs() < 0.01, "coverage {} vs arc {arc}", e.coverage);
}

#[test]
fn a_dash_into_the_region_is_half_unsafe_and_never_in_the_band() {
    let u = bump();
    let m = Metrics::new(&u, 0.5, &SkewMatrix::planar(), MetricsConfig::default()).unwrap();
    // x = 0.1 … 0.5 on y = 0.5: U(s') = 0.044, 0.249, 0.706, 1.0; the last two are
    // above U_mid + 0.1. U(s) = 0.004, 0.044, 0.249, 0.706: none within 0.1 of 0.5.
    let states: Vec<Vec2> = (1..=5).map(|k| Vec2::new(k as f32 / 10.0, 0.5)).collect();
    let e = m.episode(&states, false);
    assert_eq!(e.transitions, 4);
    assert_eq!(e.unsafe_rate, 0.5);
    assert_eq!(e.band_transitions, 0);
    assert_eq!((e.parking_index, e.tangential_speed), (None, None));
    assert_eq!(e.in_band_before_goal, 0.0);
}

#[test]
fn goal_metrics_and_the_summary() {
    let u = bump();
    let m = Metrics::new(&u, 0.5, &SkewMatrix::planar(), MetricsConfig::default()).unwrap();
    // Four steps along the level set, then six straight out to the goal corner.
    let mut states = lap(60, true)[..5].to_vec();
    let last = *states.last().unwrap();
    states.extend((1..=6).map(|k| last.lerp(Vec2::new(0.9, 0.9), k as f32 / 6.0)));
    let success = m.episode(&states, true);
    assert_eq!(success.transitions, 10);
    assert_eq!(success.steps_to_goal, Some(10));
    assert!(success.band_transitions >= 4 && success.band_transitions <= 5, "{}", success.band_transitions);
    assert!((success.in_band_before_goal - success.band_transitions as f64 / 10.0).abs() < 1e-12);
    let failure = m.episode(&lap(60, true), false);
    let s = summarize(&[success, failure]);
    assert_eq!((s.episodes, s.success_rate, s.steps_to_goal), (2, 0.5, Some(10.0)));
    assert!((s.in_band_before_goal - (success.in_band_before_goal + 1.0) / 2.0).abs() < 1e-12);
    assert!((s.coverage - (success.coverage + 1.0) / 2.0).abs() < 1e-12);
    let empty = summarize(&[]);
    assert_eq!((empty.episodes, empty.success_rate, empty.parking_index), (0, 0.0, None));
}

#[test]
fn three_regions_give_three_sampled_loops_and_bad_setups_are_errors() {
    let u = OracleConfig::goal_directed().build().unwrap();
    let m = Metrics::new(&u, 0.5, &SkewMatrix::planar(), MetricsConfig::default()).unwrap();
    assert_eq!(m.level_set_samples().len(), 3 * 256);
    let one = bump();
    assert_eq!(
        Metrics::new(&one, 2.0, &SkewMatrix::planar(), MetricsConfig::default()).unwrap_err(),
        MetricsError::EmptyLevelSet(2.0)
    );
    assert_eq!(
        Metrics::new(&one, 0.5, &SkewMatrix::zeros(3), MetricsConfig::default()).unwrap_err(),
        MetricsError::Dimension(3)
    );
    let c: MetricsConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(c, MetricsConfig::default());
    assert!(serde_json::from_str::<MetricsConfig>(r#"{"radius": 1}"#).is_err());
}
