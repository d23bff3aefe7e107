//! A run configuration is checked as a whole before any work: every bad value is
//! an error that names the field by its full path, the settings two sections share
//! are made one, and the resolved value is stable.

use experiments::config::RunConfig;
use experiments::error::ConfigError;
use serde_json::{Value, json};

fn shipped(scenario: &str, design: &str) -> Value {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/default").join(scenario);
    RunConfig::profile_json(&dir, design).unwrap().0
}

/// The default goal-directed vector-field config with `pointer` set to `value`.
fn with(scenario: &str, pointer: &str, value: Value) -> RunConfig {
    let mut v = shipped(scenario, "vector-field");
    let (parent, key) = pointer.rsplit_once('/').unwrap();
    let obj = v.pointer_mut(parent).unwrap_or_else(|| panic!("{parent}")).as_object_mut().unwrap();
    obj.insert(key.to_string(), value);
    serde_json::from_value(v).unwrap()
}

fn error(run: RunConfig) -> ConfigError {
    run.resolved().expect_err("must be refused")
}

#[test]
fn every_bad_value_names_its_field() {
    let huge = json!(1_u64 << 40);
    for (scenario, pointer, value, field) in [
        ("goal-directed", "/train/n_envs", json!(0), "train.n_envs"),
        ("goal-directed", "/train/n_envs", huge.clone(), "train.n_envs"),
        ("goal-directed", "/train/eval_episodes", json!(0), "train.eval_episodes"),
        ("goal-directed", "/train/warmup_steps", json!(10_000_000), "train.warmup_steps"),
        ("goal-directed", "/train/updates_per_step", json!(0), "train.updates_per_step"),
        ("goal-directed", "/learner/batch_size", huge.clone(), "learner.batch_size"),
        ("goal-directed", "/learner/critic_hidden", huge.clone(), "learner.critic_hidden"),
        ("goal-directed", "/learner/replay_capacity", huge.clone(), "learner.replay_capacity"),
        ("goal-directed", "/learner/actor_lr", json!(-1.0), "learner.actor_lr"),
        ("goal-directed", "/learner/actor/hidden", huge.clone(), "learner.actor.hidden"),
        ("goal-directed", "/learner/action_limit", json!(0.2), "learner.action_limit"),
        // Pure exploration has no time feature, so the horizon is bootstrapped.
        ("pure-exploration", "/learner/bootstrap_at_horizon", json!(false), "learner.bootstrap_at_horizon"),
        ("goal-directed", "/metrics", json!({"coverage_radius": -1.0}), "metrics.coverage_radius"),
        ("goal-directed", "/metrics", json!({"band": -1.0}), "metrics.band"),
        ("goal-directed", "/metrics", json!({"grid_resolution": 1_u64 << 30}), "metrics.grid_resolution"),
        ("goal-directed", "/metrics", json!({"coverage_points": 0}), "metrics.coverage_points"),
        ("goal-directed", "/record", json!({"heat_resolution": 0}), "record.heat_resolution"),
        ("goal-directed", "/env/horizon", json!(0), "env.horizon"),
        ("goal-directed", "/env/monitor", json!({"band": 0.3}), "env.monitor.band"),
        ("goal-directed", "/shaping/k_rot", json!(f64::MAX), "shaping.k_rot"),
        ("goal-directed", "/oracle/bumps", json!([{"center": [0.5, 0.5], "sigma": -0.1}]), "oracle.bumps[0].sigma"),
        // A level the oracle never reaches: found now, not at the first evaluation.
        ("goal-directed", "/shaping/u_mid", json!(2.0), "shaping.u_mid"),
    ] {
        let e = error(with(scenario, pointer, value.clone()));
        assert_eq!(e.field, field, "{pointer} = {value}: {e}");
        assert!(e.to_string().starts_with(&format!("{field}: ")), "{e}");
    }
    let e = error(with("goal-directed", "/train/n_envs", json!(0)));
    assert_eq!(e.to_string(), "train.n_envs: must be at least 1 and at most 1048576, got 0");
    // 1 000 environments with 480 steps: the warm-up's 240 and the whole run both
    // end in the first step, so not one update would be made.
    let mut v = shipped("pure-exploration", "vector-field");
    (v["train"]["n_envs"], v["train"]["env_steps"], v["train"]["warmup_steps"]) = (json!(1000), json!(480), json!(240));
    let e = error(serde_json::from_value(v.clone()).unwrap());
    assert_eq!(e.field, "train.env_steps", "{e}");
    assert!(e.problem.contains("one update") && e.problem.contains("1000"), "{e}");
    // One step more than the warm-up's makes one step of updates, and runs.
    v["train"]["env_steps"] = json!(1001);
    assert!(serde_json::from_value::<RunConfig>(v).unwrap().resolved().is_ok());
}

#[test]
fn shared_settings_are_made_one_and_the_resolved_value_is_stable() {
    let run: RunConfig = serde_json::from_value(shipped("goal-directed", "vector-field")).unwrap();
    // The JSON leaves the learner's copies at their defaults; the environment decides.
    assert!(run.learner.bootstrap_at_horizon, "the learner's default");
    let resolved = run.clone().resolved().unwrap();
    assert!(!resolved.learner.bootstrap_at_horizon, "a time feature makes the horizon a true end");
    assert_eq!(resolved.learner.action_limit, 0.1, "the decimal the config wrote, not the f32's widening");
    assert_eq!(resolved.env.monitor.u_mid, resolved.shaping.u_mid().unwrap());
    assert_eq!(resolved.clone().resolved().unwrap(), resolved, "resolving twice changes nothing");
    let saved = serde_json::to_string_pretty(&resolved).unwrap();
    let reloaded: RunConfig = serde_json::from_str(&saved).unwrap();
    assert_eq!(reloaded.resolved().unwrap(), resolved, "config.json reloads as the same run");
    // A copy set to the same value as the setting it copies is fine.
    assert!(with("goal-directed", "/learner/bootstrap_at_horizon", json!(false)).resolved().is_ok());
}

/// A design file is merged onto `scenario.json`: objects key by key, anything
/// else replaced; a design file alone is a whole config.
#[test]
fn a_design_file_is_merged_onto_the_scenario_file() {
    let mut base = json!({"train": {"n_envs": 16, "seed": 0}, "oracle": {"kind": "gaussian", "center": [0.5, 0.5]}});
    experiments::config::merge(&mut base, json!({"train": {"n_envs": 4}, "oracle": {"center": [0.2, 0.3]}, "x": 1}));
    assert_eq!(
        base,
        json!({"train": {"n_envs": 4, "seed": 0}, "oracle": {"kind": "gaussian", "center": [0.2, 0.3]}, "x": 1})
    );
    let tmp = tempfile::tempdir().unwrap();
    let whole = serde_json::to_string(
        &RunConfig::from_profile(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/default/goal-directed"),
            "vector-field",
        )
        .unwrap(),
    )
    .unwrap();
    std::fs::write(tmp.path().join("vector-field.json"), &whole).unwrap();
    assert_eq!(serde_json::to_string(&RunConfig::from_profile(tmp.path(), "vector-field").unwrap()).unwrap(), whole);
    // A bad overlay names both files.
    std::fs::write(tmp.path().join("scenario.json"), &whole).unwrap();
    std::fs::write(tmp.path().join("vector-field.json"), r#"{"train": {"n_env": 4}}"#).unwrap();
    let err = RunConfig::from_profile(tmp.path(), "vector-field").unwrap_err().to_string();
    assert!(err.contains("scenario.json with") && err.contains("n_env"), "{err}");
}

/// A key named twice in a config file is refused with the key, the file and the
/// line, in a design file and in the scenario file alike (serde_json alone keeps
/// the last value).
#[test]
fn a_key_named_twice_is_refused_naming_key_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = shipped("goal-directed", "vector-field").to_string();
    std::fs::write(tmp.path().join("scenario.json"), &whole).unwrap();
    std::fs::write(tmp.path().join("vector-field.json"), "{\"train\": {\"n_envs\": 4,\n  \"n_envs\": 8}}").unwrap();
    let err = RunConfig::from_profile(tmp.path(), "vector-field").unwrap_err().to_string();
    assert!(err.contains("vector-field.json") && err.contains("duplicate key `n_envs` at line 2"), "{err}");
    std::fs::write(tmp.path().join("vector-field.json"), "{}").unwrap();
    std::fs::write(tmp.path().join("scenario.json"), whole.replacen('{', r#"{"env": {}, "#, 1)).unwrap();
    let err = RunConfig::from_profile(tmp.path(), "vector-field").unwrap_err().to_string();
    assert!(err.contains("scenario.json") && err.contains("duplicate key `env` at line 1"), "{err}");
}

#[test]
fn every_shipped_config_resolves() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    for profile in ["default", "flow", "paper", "baselines"] {
        for scenario in ["pure-exploration", "goal-directed"] {
            let dir = root.join(profile).join(scenario);
            let mut designs: Vec<String> = std::fs::read_dir(&dir)
                .unwrap()
                .filter_map(|e| e.unwrap().file_name().into_string().ok())
                .filter_map(|n| n.strip_suffix(".json").map(str::to_string))
                .filter(|n| n != "scenario")
                .collect();
            designs.sort();
            assert!(designs.len() >= 2, "{}: {designs:?}", dir.display());
            let mut shared = Vec::new();
            for design in &designs {
                let run = RunConfig::from_profile(&dir, design).unwrap_or_else(|e| panic!("{e}"));
                let mut run = run.resolved().unwrap_or_else(|e| panic!("{}/{design}: {e}", dir.display()));
                experiments::train::Experiment::new(&run).unwrap_or_else(|e| panic!("{}/{design}: {e}", dir.display()));
                (run.shaping, run.bonus, run.constraint) = Default::default();
                shared.push(run);
            }
            // The designs share everything but the reward: shaping, bonus, constraint.
            for (run, design) in shared.iter().zip(&designs) {
                assert_eq!(run, &shared[0], "{}: {design} differs from {}", dir.display(), designs[0]);
            }
            assert!(dir.join("scenario.json").is_file());
        }
    }
}

/// The surface scenario's designs resolve and build in their folder's dimension,
/// and their level set is a sphere the surface metrics can judge.
#[test]
fn every_shipped_surface_config_resolves() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/default");
    for d in [3, 4] {
        let dir = root.join(format!("surface-{d}d"));
        let mut designs = experiments::cli::designs(&dir, experiments::config::SCENARIO_FILE, None).unwrap();
        designs.sort();
        let mut expected = vec!["fixed-w", "smm", "state-intrinsic", "w-conditioned", "zig-zag"];
        if d == 3 {
            // The conditioned policy with its alignment weight chosen on seeds 20-21.
            expected.push("w-conditioned-align-4");
        }
        expected.sort();
        assert_eq!(designs, expected, "{}", dir.display());
        for design in &designs {
            let run = RunConfig::from_profile(&dir, design).unwrap_or_else(|e| panic!("{e}"));
            let e =
                experiments::train::Experiment::new(&run).unwrap_or_else(|e| panic!("{}/{design}: {e}", dir.display()));
            assert_eq!(e.config().env.dim, d);
            experiments::surface::surface_metrics(&e, Default::default()).unwrap();
        }
    }
}
