//! The shipped configs parse, build, and satisfy the paper's Assumption 1.

use boxworld::{Batch, BoxWorldConfig, TaskConfig, TimeEmbedding};
use frontier_tests::{configs_dir, read_config};
use glam::Vec2;
use oracle::{LevelSetGrid, Oracle, OracleConfig, check_regularity, extract_level_set};
use shaping::ShapingConfig;

#[test]
fn oracle_configs_match_the_spec_layouts_and_are_regular() {
    let pure: OracleConfig = read_config("oracle/pure-exploration.json").unwrap();
    assert_eq!(pure, OracleConfig::pure_exploration());
    let goal: OracleConfig = read_config("oracle/goal-directed.json").unwrap();
    assert_eq!(goal, OracleConfig::goal_directed());
    let grid = LevelSetGrid::unit_square(256);
    for (config, loops, radius) in [(pure, 1, 0.141), (goal, 3, 0.094)] {
        let u = config.build().unwrap();
        let report = check_regularity(&u, 0.5, 1.0, &grid).unwrap();
        assert!(report.min_grad_norm > 4.0, "{report:?}");
        let curves = extract_level_set(&u, 0.5, &grid).unwrap();
        assert_eq!(curves.len(), loops);
        for c in curves {
            assert!((c.length() / std::f32::consts::TAU - radius).abs() < 2e-3);
        }
    }
}

#[test]
fn shaping_configs_build_and_pay_for_orbiting() {
    let u = OracleConfig::pure_exploration().build().unwrap();
    let vf: ShapingConfig = read_config("shaping/vector-field.json").unwrap();
    assert_eq!(vf, ShapingConfig::vector_field());
    let baseline: ShapingConfig = read_config("shaping/state-intrinsic.json").unwrap();
    assert_eq!(baseline, ShapingConfig::state_intrinsic());
    // One counter-clockwise lap of the level set, 200 steps: the vector field pays
    // ≈ ∮‖∇U‖ = 2πr·‖∇U‖ ≈ 4.35; parking at one point of it pays nothing.
    let (vf, baseline) = (vf.build(2).unwrap(), baseline.build(2).unwrap());
    let r = 0.12 * (2.0 * 2.0_f32.ln()).sqrt();
    let lap: Vec<Vec2> = (0..=200)
        .map(|k| Vec2::new(0.5, 0.5) + Vec2::from_angle(k as f32 / 200.0 * std::f32::consts::TAU) * r)
        .collect();
    let orbit: f32 = lap.windows(2).map(|w| vf.reward_2d(&u, w[0], w[1])).sum();
    let grad_norm = u.value_grad_2d(lap[0]).1.length();
    assert!((orbit - std::f32::consts::TAU * r * grad_norm).abs() < 0.01 * orbit, "{orbit}");
    let parked: f32 = (0..200).map(|_| vf.reward_2d(&u, lap[0], lap[0])).sum();
    assert_eq!(parked, 0.0);
    // The baseline pays the parked agent 0.5 a step, as much as the orbit.
    let parked_baseline: f32 = (0..200).map(|_| baseline.reward_2d(&u, lap[0], lap[0])).sum();
    assert!((parked_baseline - 100.0).abs() < 0.01);
}

#[test]
fn every_shipped_json_config_parses() {
    let mut checked = 0;
    for sub in ["oracle", "shaping", "boxworld"] {
        for entry in std::fs::read_dir(configs_dir().join(sub)).unwrap() {
            let path = entry.unwrap().path();
            let rel = format!("{sub}/{}", path.file_name().unwrap().to_string_lossy());
            match sub {
                "oracle" => drop(read_config::<OracleConfig>(&rel).unwrap().build().unwrap()),
                "shaping" => drop(read_config::<ShapingConfig>(&rel).unwrap().build(2).unwrap()),
                _ => read_config::<BoxWorldConfig>(&rel).unwrap().validate().unwrap(),
            }
            checked += 1;
        }
    }
    assert!(checked >= 6);
    assert!(read_config::<OracleConfig>("oracle/missing.json").unwrap_err().contains("missing.json"));
}

#[test]
fn boxworld_configs_are_the_spec_scenarios() {
    let pure: BoxWorldConfig = read_config("boxworld/pure-exploration.json").unwrap();
    assert_eq!(pure, BoxWorldConfig::default());
    let goal: BoxWorldConfig = read_config("boxworld/goal-directed.json").unwrap();
    assert_eq!(goal.task, TaskConfig::goal_directed());
    assert_eq!(goal.time_embedding, TimeEmbedding::Linear);
    assert!(!goal.bootstraps_at_horizon(), "time in the observation: the horizon is a true end");
    assert!(pure.bootstraps_at_horizon());
}

/// An agent that steers along the level set (a hand-written orbiting policy)
/// collects the rotational reward, one that parks at the rim collects nothing.
#[test]
fn an_orbiting_policy_earns_the_vector_field_reward_and_a_parked_one_does_not() {
    let u = OracleConfig::pure_exploration().build().unwrap();
    let reward = ShapingConfig::vector_field().build(2).unwrap();
    let r = 0.12 * (2.0 * 2.0_f32.ln()).sqrt();
    let run = |orbit: bool| {
        let mut batch = Batch::new(BoxWorldConfig::default(), u.clone(), reward.clone(), 16, 3).unwrap();
        batch.reset_to(&[0.5 + r, 0.5].repeat(16)).unwrap();
        let mut total = 0.0;
        for _ in 0..59 {
            let actions: Vec<f32> = batch
                .positions()
                .chunks(2)
                .flat_map(|p| {
                    let rel = Vec2::new(p[0] - 0.5, p[1] - 0.5);
                    // Tangential step of 0.05 counter-clockwise, plus a pull back to radius r.
                    let tangent = if orbit { rel.perp().normalize() * 0.05 } else { Vec2::ZERO };
                    let radial = rel.normalize() * (r - rel.length());
                    (tangent + radial).to_array()
                })
                .collect();
            batch.step(&actions).unwrap();
            total += batch.shaping_rewards().iter().sum::<f32>() / 16.0;
        }
        total
    };
    let (orbiting, parked) = (run(true), run(false));
    assert!(orbiting > 10.0 * parked.abs().max(0.05), "orbit {orbiting}, parked {parked}");
}
