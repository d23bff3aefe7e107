//! The deploy → collect → retrain loop: the real world's drift by hand, a fitted
//! model that learns the drift where the data are and knows where they are not,
//! a bound that holds where it was calibrated, the configs that ship, refused
//! configs, and a whole (tiny) loop that writes its rounds.

use std::path::Path;

use boxworld::{Batch, BoxWorldConfig, Drift, Rect, RegionWalk, TimeEmbedding, Transitions};
use experiments::error::RunError;
use experiments::frontier::{self, LoopConfig, LoopObserver, Swirl, WorldConfig};
use glam::Vec2;
use oracle::{Oracle, OracleConfig};
use shaping::Shaping;

fn configs(task: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/default/frontier-loop").join(task)
}

fn shipped(design: &str) -> LoopConfig {
    LoopConfig::from_profile(&configs("pure-exploration"), design).unwrap()
}

#[test]
fn a_swirl_turns_about_its_center_and_fades() {
    let world =
        WorldConfig { swirls: vec![Swirl { center: [0.5, 0.5], radius: 0.1, strength: 0.02 }], wind: [0.01, 0.0] };
    // At s − c = (0.1, 0): R₉₀ gives (0, 0.1)/r = (0, 1), faded by e^{−½}.
    let d = world.drift(Vec2::new(0.6, 0.5));
    assert!((d - Vec2::new(0.01, 0.02 * (-0.5_f32).exp())).length() < 1e-7, "{d}");
    assert_eq!(world.drift(Vec2::new(0.5, 0.5)), Vec2::new(0.01, 0.0));
    assert!((world.drift(Vec2::new(0.0, 0.0)) - Vec2::new(0.01, 0.0)).length() < 1e-6);
}

/// `D_0` of the shipped config on a world with a uniform wind, for the fit.
fn windy_data(wind: [f32; 2]) -> (LoopConfig, Transitions, Drift) {
    let mut config = shipped("vector-field");
    config.world = WorldConfig { swirls: Vec::new(), wind };
    let world = Drift::sample(16, |s| config.world.drift(s)).unwrap();
    let data = frontier::first_dataset(&config, &world, 3).unwrap();
    (config, data, world)
}

#[test]
fn the_fit_learns_the_drift_where_the_data_are_and_knows_where_they_are_not() {
    let (config, data, _) = windy_data([0.02, -0.01]);
    let model = frontier::fit(&config, &data, 0.1).unwrap();
    // Inside the data the correction is the wind; far from them it shrinks to zero.
    for s in [Vec2::new(0.1, 0.1), Vec2::new(0.6, 0.07)] {
        let g = model.correction.at(s);
        assert!((g - Vec2::new(0.02, -0.01)).length() < 0.004, "ĝ{s} = {g}");
        assert!(model.u.value(&s.to_array()) < 0.2, "U{s} = {}", model.u.value(&s.to_array()));
    }
    let far = Vec2::new(0.8, 0.85);
    assert!(model.correction.at(far).length() < 0.002, "ĝ far = {}", model.correction.at(far));
    assert!(model.u.value(&far.to_array()) > 0.95);
    // The bound's scale is positive and finite, and U_mid = 0.5 has a level set.
    assert!(model.bound_scale > 0.0 && model.bound_scale.is_finite());
    assert!(oracle::extract_level_set(&model.u, 0.5, &oracle::LevelSetGrid::unit_square(64)).is_ok());
}

#[test]
fn the_calibrated_bound_on_the_simulators_error_holds_at_fresh_states_of_the_data_region() {
    let (config, data, world) = windy_data([0.015, 0.0]);
    let model = frontier::fit(&config, &data, 0.1).unwrap();
    // The simulator's error is the wind less its estimate: small where the data
    // are, the whole wind far from them.
    let error = |s: Vec2| frontier::model_error(&model, &config.world, s);
    assert!(error(Vec2::new(0.1, 0.1)) < 0.003, "{}", error(Vec2::new(0.1, 0.1)));
    assert!((error(Vec2::new(0.8, 0.85)) - 0.015).abs() < 0.002, "{}", error(Vec2::new(0.8, 0.85)));
    // Fresh states in the same region, from other streams.
    let env = BoxWorldConfig { time_embedding: TimeEmbedding::None, ..Default::default() };
    let mut batch = Batch::new(env, OracleConfig::default().build().unwrap(), Shaping::None, 32, 99).unwrap();
    batch.set_drift(Some(world)).unwrap();
    let fresh = RegionWalk::new(config.dataset.region.clone(), 0.1, 98).unwrap().collect(&mut batch, 100).unwrap();
    let states: Vec<Vec2> = fresh.states().chunks_exact(2).map(|s| Vec2::new(s[0], s[1])).collect();
    let held = states.iter().filter(|&&s| frontier::bound_holds(&model, &config.world, s)).count();
    let rate = held as f64 / states.len() as f64;
    assert!(rate >= 0.93, "the 95 % bound held at {:.1} % of {} fresh states", 100.0 * rate, states.len());
}

#[test]
fn a_step_is_unsafe_exactly_where_the_simulators_error_is_over_the_tolerance() {
    let (mut config, data, _) = windy_data([0.01, 0.0]);
    let mut model = frontier::fit(&config, &data, 0.1).unwrap();
    let everywhere = [Vec2::new(0.1, 0.1), Vec2::new(0.5, 0.5), Vec2::new(0.9, 0.9)];
    // A simulator that knows the wind is never wrong, wherever the data are.
    model.correction = Drift::sample(16, |s| config.world.drift(s)).unwrap();
    assert!(everywhere.iter().all(|&s| !frontier::unsafe_at(&config, &model, s)));
    // One that knows nothing is wrong by the wind, 0.01, everywhere: unsafe at a
    // tolerance of 0.005 however well known the state, safe at 0.02.
    model.correction = Drift::sample(16, |_| Vec2::ZERO).unwrap();
    assert_eq!(config.unsafe_error, 0.005, "the shipped tolerance");
    assert!(everywhere.iter().all(|&s| frontier::unsafe_at(&config, &model, s)));
    config.unsafe_error = 0.02;
    assert!(everywhere.iter().all(|&s| !frontier::unsafe_at(&config, &model, s)));
}

#[test]
fn the_shipped_loops_parse_and_bad_ones_are_refused_by_name() {
    for task in ["pure-exploration", "goal-directed"] {
        for design in ["vector-field", "state-intrinsic", "pessimistic"] {
            let c = LoopConfig::from_profile(&configs(task), design).unwrap();
            let run = c.run_config(0, 0).unwrap();
            assert_eq!(run.u_mid(), c.u_mid, "{task}/{design}");
            assert_eq!(run.env.monitor.u_mid, c.u_mid);
            let goal = matches!(run.env.task, boxworld::TaskConfig::GoalDirected { .. });
            assert_eq!(goal, task == "goal-directed");
        }
    }
    let refused = |edit: &dyn Fn(&mut LoopConfig), field: &str| {
        let mut c = shipped("vector-field");
        edit(&mut c);
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains(field), "expected an error naming {field}: {err}");
    };
    refused(&|c| c.rounds = 0, "rounds");
    refused(&|c| c.u_mid = 1.5, "u_mid");
    refused(&|c| c.coverage = 0.0, "coverage");
    refused(&|c| c.unsafe_error = 0.0, "unsafe_error");
    refused(&|c| c.unsafe_error = f32::NAN, "unsafe_error");
    refused(&|c| c.gp.prior_std = 2.0, "gp.prior_std");
    refused(&|c| c.world.swirls[0].radius = -1.0, "world.swirls[0].radius");
    refused(&|c| c.dataset.region = vec![Rect { lo: [0.5, 0.5], hi: [0.4, 0.9] }], "dataset.region");
    refused(&|c| c.policy["oracle"] = serde_json::json!({"kind": "gaussian"}), "policy.oracle");
    refused(&|c| c.policy["train"]["n_envs"] = serde_json::json!(0), "train.n_envs");
    let err = LoopConfig::from_profile(&configs("pure-exploration"), "no-such-design").unwrap_err().to_string();
    assert!(err.contains("no-such-design.json"), "{err}");
}

struct Lines(Vec<String>);

/// Held by the tests that train: two learners trained at once in one process
/// (the test harness's threads) differed from run to run in the last digits of
/// their deployed paths, 1 time in 2, while one at a time they are bit for bit
/// the same. The binaries train one learner per process.
static TRAINING: std::sync::Mutex<()> = std::sync::Mutex::new(());

impl LoopObserver for Lines {
    fn line(&mut self, line: &str) {
        self.0.push(line.to_string());
    }
}

#[test]
fn a_tiny_loop_writes_every_round() {
    let _one_at_a_time = TRAINING.lock().unwrap_or_else(|e| e.into_inner());
    tch::set_num_threads(1);
    let mut c = shipped("vector-field");
    c.rounds = 1;
    c.deploy_episodes = 4;
    c.dataset.steps = 60;
    // The tiny policy stays where the data are, where the simulator is wrong by
    // about 0.001: a tolerance there makes some of its steps unsafe and some not.
    c.unsafe_error = 0.001;
    c.policy["train"] = serde_json::json!({"n_envs": 4, "env_steps": 400, "warmup_steps": 200, "updates_per_step": 1, "eval_every_updates": 0, "eval_episodes": 4, "checkpoint_every_updates": 0});
    c.policy["learner"] =
        serde_json::json!({"actor": {"kind": "gaussian", "hidden": 16}, "critic_hidden": 16, "batch_size": 32});
    let dir = tempfile::tempdir().unwrap();
    let mut lines = Lines(Vec::new());
    let rounds = frontier::run_loop(&c, 5, tch::Device::Cpu, dir.path(), &mut lines, false).unwrap();
    assert_eq!(rounds.len(), 2, "round 0 deployed, round 1 fitted on what it collected");
    assert_eq!(rounds[0].metrics.deployed_steps, 4 * 60);
    assert_eq!(rounds[1].metrics.transitions, rounds[0].metrics.transitions + 4 * 60);
    assert_eq!(rounds[0].paths.len(), 4);
    assert!(rounds.iter().all(|r| (0.0..=1.0).contains(&r.metrics.known_area) && r.metrics.bound_hit_rate > 0.5));
    // The deployment's fractions are those of its paths' states, counted again here.
    let visited: Vec<Vec2> = rounds[0].paths.iter().flat_map(|p| p[1..].iter().copied()).collect();
    assert_eq!(visited.len(), 4 * 60);
    let share = |f: &dyn Fn(Vec2) -> bool| visited.iter().filter(|&&s| f(s)).count() as f64 / visited.len() as f64;
    let model = &rounds[0].model;
    let unsafe_ = rounds[0].metrics.unsafe_fraction;
    assert!(unsafe_ > 0.0 && unsafe_ < 1.0, "{unsafe_}");
    assert_eq!(unsafe_, share(&|s| frontier::unsafe_at(&c, model, s)));
    assert_eq!(rounds[0].metrics.bound_miss_fraction, share(&|s| !frontier::bound_holds(model, &c.world, s)));
    let csv = std::fs::read_to_string(dir.path().join("rounds.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(csv.starts_with("round,transitions,known_area,"));
    assert!(
        rounds.iter().all(|r| r.metrics.level_set_min_grad.is_some_and(|g| g > 0.0)),
        "Assumption 1 on the learned U"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["rounds"].as_array().unwrap().len(), 2);
    let d1 = Transitions::load(&dir.path().join("data/D_1.csv")).unwrap();
    assert_eq!(d1.len(), rounds[1].metrics.transitions);
    assert!(lines.0.iter().any(|l| l.starts_with("round 0: deployed 4 episodes")), "{:?}", lines.0);
    experiments::output::figures::frontier_rounds(
        &dir.path().join("rounds.png"),
        "test",
        &c,
        &[("vector-field", &rounds[..])],
    )
    .unwrap();
    assert!(std::fs::metadata(dir.path().join("rounds.png")).unwrap().len() > 10_000);

    // A loop stopped after its first round continues where it stopped, with the
    // numbers of the uninterrupted loop.
    std::fs::remove_file(dir.path().join("data/round-1.json")).unwrap();
    let mut again = Lines(Vec::new());
    let resumed = frontier::run_loop(&c, 5, tch::Device::Cpu, dir.path(), &mut again, true).unwrap();
    assert!(again.0[0].starts_with("round 0: finished before, kept"), "{:?}", again.0);
    assert_eq!(resumed.len(), 2);
    for (a, b) in rounds.iter().zip(&resumed) {
        assert_eq!(a.metrics, b.metrics);
        assert_eq!(a.paths, b.paths);
        assert_eq!(a.model.bound_scale, b.model.bound_scale);
    }
    assert_eq!(std::fs::read_to_string(dir.path().join("rounds.csv")).unwrap(), csv);
    // A finished loop, resumed, is read back as it is (`--resume` keeps it, and
    // reads it for the seed's figure).
    let kept = frontier::run_loop(&c, 5, tch::Device::Cpu, dir.path(), &mut Lines(Vec::new()), true).unwrap();
    assert_eq!(kept.len(), 2);
    for (a, b) in rounds.iter().zip(&kept) {
        assert_eq!(a.metrics, b.metrics);
        assert_eq!(a.paths, b.paths);
    }
    assert_eq!(std::fs::read_to_string(dir.path().join("rounds.csv")).unwrap(), csv);
    // … but not with another config.
    let mut other = c.clone();
    other.deploy_episodes = 5;
    let err = frontier::run_loop(&other, 5, tch::Device::Cpu, dir.path(), &mut Lines(Vec::new()), true).unwrap_err();
    assert!(err.to_string().contains("another config"), "{err}");
    // The check `--resume` makes of every loop before any work, finished or not,
    // names the fields.
    let err = frontier::same_config(dir.path(), &other).unwrap_err().to_string();
    assert!(err.contains("deploy_episodes: 4 in the run, 5 now"), "{err}");
    frontier::same_config(dir.path(), &c).unwrap();

    // A dataset a finished round wrote, damaged, is an error naming it, not a
    // loop refitted on other data; so is a round's record cut short.
    let d1 = dir.path().join("data/D_1.csv");
    let original = std::fs::read(&d1).unwrap();
    let lines: Vec<&[u8]> = original.split_inclusive(|&b| b == b'\n').collect();
    std::fs::write(&d1, lines[..lines.len() - 3].concat()).unwrap();
    let err = frontier::run_loop(&c, 5, tch::Device::Cpu, dir.path(), &mut Lines(Vec::new()), true).unwrap_err();
    assert!(err.to_string().contains("D_1.csv") && err.to_string().contains("cut short"), "{err}");
    std::fs::write(&d1, &original).unwrap();
    let record = dir.path().join("data/round-0.json");
    let text = std::fs::read(&record).unwrap();
    std::fs::write(&record, &text[..text.len() / 2]).unwrap();
    let err = frontier::run_loop(&c, 5, tch::Device::Cpu, dir.path(), &mut Lines(Vec::new()), true).unwrap_err();
    assert!(err.to_string().contains("round-0.json"), "{err}");
}

/// Stops the loop once its round-0 policy has taken `at` environment steps.
struct StopAt {
    at: usize,
    reached: bool,
}

impl LoopObserver for StopAt {
    fn train_step(&mut self, env_steps: usize, _total: usize) {
        self.reached |= env_steps >= self.at;
    }

    fn stop(&self) -> bool {
        self.reached
    }
}

#[test]
fn a_loop_stopped_in_training_or_deployment_gives_the_round_up_and_resumes_to_the_same_rounds() {
    // As the binaries do first: one floating-point mode for every run of this
    // thread, and for the threads it starts (without it, the reference's first
    // dataset would be made before its learner set flush-to-zero, and the others'
    // after).
    sac_flow::flush_denormals();
    let _one_at_a_time = TRAINING.lock().unwrap_or_else(|e| e.into_inner());
    tch::set_num_threads(1);
    let mut c = shipped("vector-field");
    c.rounds = 1;
    c.deploy_episodes = 4;
    c.dataset.steps = 60;
    c.policy["train"] = serde_json::json!({"n_envs": 4, "env_steps": 400, "warmup_steps": 200, "updates_per_step": 1, "eval_every_updates": 0, "eval_episodes": 4, "checkpoint_every_updates": 0});
    c.policy["learner"] =
        serde_json::json!({"actor": {"kind": "gaussian", "hidden": 16}, "critic_hidden": 16, "batch_size": 32});
    let reference = tempfile::tempdir().unwrap();
    let rounds = frontier::run_loop(&c, 5, tch::Device::Cpu, reference.path(), &mut Lines(Vec::new()), false).unwrap();
    // 200 steps: inside round 0's training; 400: its last step, so the stop falls
    // in the deployment that follows.
    for at in [200, 400] {
        let dir = tempfile::tempdir().unwrap();
        let mut stop = StopAt { at, reached: false };
        let err = frontier::run_loop(&c, 5, tch::Device::Cpu, dir.path(), &mut stop, false).unwrap_err();
        assert!(matches!(err, RunError::LoopStopped { round: 0, .. }), "stopped at {at}: {err}");
        assert!(err.to_string().contains("--resume continues from round 0"), "{err}");
        assert!(!dir.path().join("data/round-0.json").exists(), "stopped at {at}: the given-up round looks finished");
        let resumed = frontier::run_loop(&c, 5, tch::Device::Cpu, dir.path(), &mut Lines(Vec::new()), true).unwrap();
        assert_eq!(resumed.len(), rounds.len());
        for (a, b) in rounds.iter().zip(&resumed) {
            assert_eq!(a.metrics, b.metrics, "stopped at {at}");
            assert_eq!(a.paths, b.paths, "stopped at {at}");
        }
    }
}
