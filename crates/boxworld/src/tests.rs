//! Unit tests with hand-computed numbers: rewards, goal, horizon, walls, start
//! region, autoreset, noise statistics, the real dynamics, determinism, bad input.

use glam::Vec2;
use oracle::{AnyOracle, Oracle, OracleConfig};
use shaping::{Shaping, ShapingConfig};

use crate::*;

fn quiet(task: TaskConfig) -> BoxWorldConfig {
    BoxWorldConfig { task, noise_std: 0.0, ..Default::default() }
}

fn bump() -> AnyOracle {
    OracleConfig::pure_exploration().build().unwrap()
}

fn batch(config: BoxWorldConfig, shaping: ShapingConfig, n: usize) -> Batch {
    Batch::new(config, bump(), shaping.build(2).unwrap(), n, 7).unwrap()
}

#[test]
fn goal_directed_step_reward_by_hand() {
    let mut b = batch(quiet(TaskConfig::goal_directed()), ShapingConfig::None, 1);
    b.reset_to(&[0.3, 0.4]).unwrap();
    b.step(&[0.05, 0.1]).unwrap();
    // ‖s − g‖ = ‖(−0.6, −0.5)‖, ‖s' − g‖ = ‖(−0.55, −0.4)‖
    let expected = 10.0 * (0.36_f32 + 0.25).sqrt() - 10.0 * (0.3025_f32 + 0.16).sqrt() - 0.01;
    assert!((b.base_rewards()[0] - expected).abs() < 1e-5, "{} vs {expected}", b.base_rewards()[0]);
    assert_eq!(b.rewards()[0], b.base_rewards()[0]);
    assert_eq!(b.shaping_rewards()[0], 0.0);
    assert!(!b.terminated()[0] && !b.truncated()[0]);
    assert!((b.obs()[0] - 0.35).abs() < 1e-6 && (b.obs()[1] - 0.5).abs() < 1e-6);
}

#[test]
fn goal_bonus_terminates_and_autoresets() {
    let mut b = batch(quiet(TaskConfig::goal_directed()), ShapingConfig::None, 1);
    b.reset_to(&[0.84, 0.9]).unwrap();
    b.step(&[0.1, 0.0]).unwrap(); // to (0.94, 0.9): distance 0.04 ≤ 0.05
    let expected = 10.0 * (0.06 - 0.04) - 0.01 + 20.0;
    assert!((b.base_rewards()[0] - expected).abs() < 1e-5, "{}", b.base_rewards()[0]);
    assert!(b.terminated()[0] && !b.truncated()[0]);
    assert!((b.final_obs()[0] - 0.94).abs() < 1e-6 && (b.final_obs()[1] - 0.9).abs() < 1e-6);
    // Same-step autoreset: the new episode's first observation, in the start region.
    let (x, y) = (b.obs()[0], b.obs()[1]);
    assert!((0.05..=0.2).contains(&x) && (0.05..=0.2).contains(&y), "({x}, {y})");
    assert_eq!(b.steps_in_episode()[0], 0);
    let ep = b.episodes()[0].expect("the episode ended");
    assert_eq!(ep.length, 1);
    assert!(ep.terminated);
    assert!((ep.base_return - expected).abs() < 1e-5);
    // The next step starts from the reset state.
    b.step(&[0.0, 0.0]).unwrap();
    assert!(b.episodes()[0].is_none());
    assert_eq!(&b.final_obs()[..2], &[x, y]);
}

#[test]
fn horizon_truncates_at_step_60_and_time_embedding_counts_up() {
    let config = BoxWorldConfig { time_embedding: TimeEmbedding::Linear, ..quiet(TaskConfig::PureExploration) };
    let mut b = batch(config, ShapingConfig::vector_field(), 2);
    assert_eq!(b.obs_dim(), 3);
    b.reset_to(&[0.1, 0.1, 0.9, 0.9]).unwrap();
    for t in 1..60 {
        b.step(&[0.0; 4]).unwrap();
        assert!(!b.truncated()[0] && !b.terminated()[0], "ended early at {t}");
        assert!((b.obs()[2] - t as f32 / 60.0).abs() < 1e-6);
    }
    b.step(&[0.0; 4]).unwrap();
    assert!(b.truncated().iter().all(|&t| t) && b.terminated().iter().all(|&t| !t));
    assert_eq!(b.final_obs()[2], 1.0);
    assert_eq!(b.obs()[2], 0.0);
    let ep = b.episodes()[1].unwrap();
    assert_eq!((ep.length, ep.terminated), (60, false));
    // Pure exploration: the goal region does not end the episode, no base reward.
    assert_eq!(ep.base_return, 0.0);
}

#[test]
fn actions_are_clipped_and_walls_clip_the_state() {
    let mut b = batch(quiet(TaskConfig::PureExploration), ShapingConfig::None, 3);
    b.reset_to(&[0.5, 0.5, 0.98, 0.5, 0.03, 0.01]).unwrap();
    b.step(&[5.0, -5.0, 0.1, 0.0, -0.1, -0.1]).unwrap();
    let o = b.obs();
    assert!((o[0] - 0.6).abs() < 1e-6 && (o[1] - 0.4).abs() < 1e-6, "action clipped to ±0.1: {:?}", &o[..2]);
    assert_eq!((o[2], o[3]), (1.0, 0.5));
    assert_eq!((o[4], o[5]), (0.0, 0.0));
}

#[test]
fn resets_are_uniform_in_the_start_region() {
    let mut b = batch(BoxWorldConfig::default(), ShapingConfig::None, 4000);
    let obs = b.reset().to_vec();
    let xs: Vec<f32> = obs.chunks(2).map(|p| p[0]).collect();
    assert!(obs.iter().all(|v| (0.05..0.2).contains(v)));
    let mean = xs.iter().sum::<f32>() / xs.len() as f32;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / xs.len() as f32;
    // Uniform on [0.05, 0.2]: mean 0.125, std 0.15/√12 ≈ 0.0433.
    assert!((mean - 0.125).abs() < 0.003 && (var.sqrt() - 0.0433).abs() < 0.002, "{mean} {}", var.sqrt());
}

/// Mean and standard deviation of the x and y displacements of one step from `start`.
fn displacement_stats(dynamics: Dynamics, start: Vec2) -> (f32, f32) {
    let n = 20_000;
    let config = BoxWorldConfig { dynamics, ..Default::default() };
    let mut b = batch(config, ShapingConfig::None, n);
    b.reset_to(&start.to_array().repeat(n)).unwrap();
    b.step(&vec![0.0; 2 * n]).unwrap();
    let d: Vec<f32> = b.final_obs().chunks(2).flat_map(|p| [p[0] - start.x, p[1] - start.y]).collect();
    let mean = d.iter().sum::<f32>() / d.len() as f32;
    let std = (d.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / d.len() as f32).sqrt();
    (mean, std)
}

#[test]
fn simulator_noise_has_standard_deviation_0_01() {
    let (mean, std) = displacement_stats(Dynamics::Simulator, Vec2::new(0.5, 0.5));
    assert!(mean.abs() < 2e-4 && (std - 0.01).abs() < 2e-4, "mean {mean}, std {std}");
}

#[test]
fn real_dynamics_add_noise_that_grows_with_u() {
    let u = bump();
    for start in [Vec2::new(0.5, 0.5), Vec2::new(0.6, 0.55), Vec2::new(0.65, 0.6), Vec2::new(0.3, 0.3)] {
        let level = u.value_grad_2d(start).0;
        let (mean, std) = displacement_stats(Dynamics::Real, start);
        // Independent Gaussians: σ² = 0.01² + (κ·U/A_max)², κ = 0.05, A_max = 1.
        let expected = (0.01_f32.powi(2) + (0.05 * level).powi(2)).sqrt();
        assert!(
            mean.abs() < 2e-3 && ((std - expected) / expected).abs() < 0.03,
            "U = {level}: std {std} vs {expected}"
        );
    }
    // The simulator ignores U.
    let (_, std) = displacement_stats(Dynamics::Simulator, Vec2::new(0.5, 0.5));
    assert!((std - 0.01).abs() < 2e-4);
}

#[test]
fn shaping_rewards_come_from_the_shaping_crate() {
    let oracle = bump();
    for config in [ShapingConfig::vector_field(), ShapingConfig::state_intrinsic()] {
        let reward = config.build(2).unwrap();
        let mut b = Batch::new(
            BoxWorldConfig { task: TaskConfig::goal_directed(), ..Default::default() },
            oracle.clone(),
            reward.clone(),
            64,
            1,
        )
        .unwrap();
        let mut obs = b.obs().to_vec();
        for step in 0..70 {
            let actions: Vec<f32> = (0..128).map(|k| 0.1 * (((k * 7 + step * 3) % 11) as f32 / 5.0 - 1.0)).collect();
            b.step(&actions).unwrap();
            for i in 0..64 {
                let (s, sn) =
                    (Vec2::new(obs[2 * i], obs[2 * i + 1]), Vec2::new(b.final_obs()[2 * i], b.final_obs()[2 * i + 1]));
                let expected = reward.reward_2d(&oracle, s, sn);
                assert!((b.shaping_rewards()[i] - expected).abs() <= 1e-6 * expected.abs().max(1.0));
                assert_eq!(b.rewards()[i], b.base_rewards()[i] + b.shaping_rewards()[i]);
            }
            obs.copy_from_slice(b.obs());
        }
    }
}

#[test]
fn episode_statistics_count_band_and_unsafe_transitions() {
    let r = 0.12 * (2.0 * 2.0_f32.ln()).sqrt();
    let config = BoxWorldConfig { horizon: 3, ..quiet(TaskConfig::PureExploration) };
    let mut b = batch(config, ShapingConfig::state_intrinsic(), 1);
    // From the level set (in the band) to 0.0413 from the center (U ≈ 0.94 > 0.6:
    // unsafe), then to the center (U = 1, unsafe), then stay (unsafe).
    b.reset_to(&[0.5 + r, 0.5]).unwrap();
    b.step(&[-0.1, 0.0]).unwrap();
    b.step(&[-0.0413, 0.0]).unwrap();
    b.step(&[0.0, 0.0]).unwrap();
    let ep = b.episodes()[0].unwrap();
    assert_eq!(ep.length, 3);
    assert_eq!(ep.band_transitions, 1, "{ep:?}");
    assert_eq!(ep.unsafe_transitions, 3, "{ep:?}");
    // State-intrinsic shaping: U(s') − 10·1{unsafe} each step.
    let u1 = (-(0.0413_f32).powi(2) / 0.0288).exp();
    let expected = (u1 - 10.0) + (1.0 - 10.0) + (1.0 - 10.0);
    assert!((ep.shaping_return - expected).abs() < 1e-3, "{} vs {expected}", ep.shaping_return);
}

fn run_trajectory(threads: usize, dynamics: Dynamics) -> Vec<u32> {
    run_with(threads, dynamics, TaskConfig::goal_directed(), ShapingConfig::vector_field(), Kernel::preferred())
}

fn run_with(threads: usize, dynamics: Dynamics, task: TaskConfig, shaping: ShapingConfig, kernel: Kernel) -> Vec<u32> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| trajectory(dynamics, task, shaping, kernel))
}

/// 130 steps of a batch of three chunks and a bit, on whatever pool the calling
/// thread steps with: every observation, reward and flag.
fn trajectory(dynamics: Dynamics, task: TaskConfig, shaping: ShapingConfig, kernel: Kernel) -> Vec<u32> {
    let n = 3 * ENV_CHUNK + 17;
    let oracle = match task {
        TaskConfig::PureExploration => OracleConfig::pure_exploration(),
        TaskConfig::GoalDirected { .. } => OracleConfig::goal_directed(),
    };
    let config = BoxWorldConfig { task, dynamics, time_embedding: TimeEmbedding::Fourier(2), ..Default::default() };
    let mut b = Batch::new(config, oracle.build().unwrap(), shaping.build(2).unwrap(), n, 99).unwrap();
    b.set_kernel(kernel).unwrap();
    let mut record = Vec::new();
    for step in 0..130 {
        let actions: Vec<f32> = (0..2 * n).map(|k| 0.12 * (((k * 31 + step * 17) % 23) as f32 / 11.0 - 1.0)).collect();
        b.step(&actions).unwrap();
        record.extend(b.obs().iter().chain(b.final_obs()).chain(b.rewards()).map(|x| x.to_bits()));
        record.extend(b.terminated().iter().chain(b.truncated()).map(|&f| f as u32));
    }
    record
}

/// A caller outside every pool (stepping on the global one), a caller that is
/// one of its pool's threads, and a pool thread (`install`) step alike.
#[test]
fn identical_whether_the_caller_is_in_the_pool_or_not() {
    let run =
        || trajectory(Dynamics::Real, TaskConfig::goal_directed(), ShapingConfig::vector_field(), Kernel::preferred());
    // Fresh threads: a thread that joins a pool stays in it.
    let outside = std::thread::spawn(run).join().unwrap();
    let member = std::thread::spawn(move || {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).use_current_thread().build().unwrap();
        assert_eq!(pool.current_thread_index(), Some(0), "the calling thread is the pool's first");
        run()
    })
    .join()
    .unwrap();
    assert!(outside == member, "a caller in the pool steps differently");
    let installed =
        run_with(2, Dynamics::Real, TaskConfig::goal_directed(), ShapingConfig::vector_field(), Kernel::preferred());
    assert!(outside == installed, "a step inside `install` differs");
}

#[test]
fn identical_on_one_and_two_threads() {
    for dynamics in [Dynamics::Simulator, Dynamics::Real] {
        assert!(run_trajectory(1, dynamics) == run_trajectory(2, dynamics), "trajectories differ across thread counts");
    }
}

/// Every SIMD kernel this CPU runs gives the same trajectories, bit for bit, for
/// every task, dynamics and reward.
#[test]
fn every_kernel_gives_the_same_trajectories() {
    let kernels = Kernel::supported();
    let missing: Vec<Kernel> = Kernel::ALL.into_iter().filter(|k| !kernels.contains(k)).collect();
    eprintln!(
        "kernels compared with the portable one: {:?}; not compared (this CPU lacks them): {missing:?}",
        &kernels[1..]
    );
    require_kernels(&kernels);
    let shapings = [
        ShapingConfig::vector_field(),
        serde_json::from_str(r#"{"kind": "vector_field", "alignment": "potential_difference"}"#).unwrap(),
        ShapingConfig::state_intrinsic(),
        ShapingConfig::None,
    ];
    for task in [TaskConfig::PureExploration, TaskConfig::goal_directed()] {
        for dynamics in [Dynamics::Simulator, Dynamics::Real] {
            for shaping in &shapings {
                let reference = run_with(1, dynamics, task, shaping.clone(), Kernel::Portable);
                for &k in &kernels[1..] {
                    assert!(
                        run_with(1, dynamics, task, shaping.clone(), k) == reference,
                        "{k} differs from portable: {task:?}, {dynamics:?}, {shaping:?}"
                    );
                }
            }
        }
    }
}

/// Fails unless every kernel named in `FRONTIER_REQUIRE_KERNELS` (a comma-separated
/// list, which `cargo xtask test` sets to `avx2` on x86-64) is among `compared`: a
/// kernel that cannot run here is reported as not compared, and where one is
/// required that is a failure, not a pass.
pub(crate) fn require_kernels(compared: &[Kernel]) {
    let required = std::env::var("FRONTIER_REQUIRE_KERNELS").unwrap_or_default();
    for name in required.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        let k: Kernel = name.parse().unwrap_or_else(|e| panic!("FRONTIER_REQUIRE_KERNELS: {e}"));
        assert!(
            compared.contains(&k),
            "the {k} kernel was not compared: this CPU does not run it, but FRONTIER_REQUIRE_KERNELS={required} \
             requires it (set FRONTIER_REQUIRE_KERNELS= to run the suite on a CPU without it)"
        );
    }
}

#[test]
fn a_kernel_is_set_only_where_the_cpu_runs_it() {
    let mut b = batch(BoxWorldConfig::default(), ShapingConfig::vector_field(), 4);
    assert_eq!(b.kernel(), Kernel::preferred());
    for k in Kernel::ALL {
        let before = b.kernel();
        match b.set_kernel(k) {
            Ok(()) => assert!(k.is_supported() && b.kernel() == k),
            Err(e) => {
                assert!(!k.is_supported() && b.kernel() == before);
                assert!(e.to_string().contains("`kernel`") && e.to_string().contains(k.name()), "{e}");
            }
        }
    }
}

#[test]
fn seeds_give_distinct_streams() {
    let make = |seed| {
        let mut b = Batch::new(BoxWorldConfig::default(), bump(), Shaping::None, 100, seed).unwrap();
        b.step(&[0.0; 200]).unwrap();
        b.obs().to_vec()
    };
    assert_eq!(make(1), make(1));
    assert_ne!(make(1), make(2));
    let obs = make(1);
    let distinct: std::collections::HashSet<u32> = obs.iter().map(|x| x.to_bits()).collect();
    assert_eq!(distinct.len(), obs.len(), "environments of one batch share a stream");
}

/// In a batch of several chunks (whose actions are checked in parallel, in blocks),
/// the first action that is not finite is the one reported, wherever it is, and
/// nothing is stepped.
#[test]
fn a_bad_action_anywhere_in_a_large_batch_is_found() {
    let n = 16 * ENV_CHUNK + 5;
    let mut b = batch(BoxWorldConfig::default(), ShapingConfig::vector_field(), n);
    let before = b.state();
    for (k, bad) in [(0, f32::NAN), (257, f32::NEG_INFINITY), (9 * ENV_CHUNK + 1, f32::INFINITY), (2 * n - 1, f32::NAN)]
    {
        let mut actions = vec![0.05; 2 * n];
        actions[k] = bad;
        actions[2 * n - 1] = f32::NAN;
        let err = b.step(&actions).unwrap_err();
        assert!(
            matches!(err, BoxWorldError::InvalidAction { env, component, .. } if (env, component) == (k / 2, k % 2)),
            "{k}: {err}"
        );
        assert!(b.state() == before, "a rejected step changes nothing");
    }
    // The largest finite values pass.
    assert!(b.step(&vec![f32::MAX; 2 * n]).is_ok() && b.step(&vec![-f32::MAX; 2 * n]).is_ok());
}

#[test]
fn bad_input_is_an_error_that_says_what_was_wrong() {
    let mut b = batch(BoxWorldConfig::default(), ShapingConfig::vector_field(), 4);
    let before = b.obs().to_vec();
    let mut actions = vec![0.0; 8];
    actions[5] = f32::NAN;
    assert!(
        matches!(b.step(&actions), Err(BoxWorldError::InvalidAction { env: 2, component: 1, value }) if value.is_nan())
    );
    actions[5] = f32::INFINITY;
    let err = b.step(&actions).unwrap_err();
    assert!(matches!(err, BoxWorldError::InvalidAction { env: 2, component: 1, value } if value == f32::INFINITY));
    assert!(err.to_string().contains("environment 2"), "{err}");
    assert_eq!(b.obs(), &before[..], "a rejected step changes nothing");
    assert!(matches!(b.step(&[0.0; 7]), Err(BoxWorldError::BufferLength { argument: "actions", expected: 8, got: 7 })));
    assert!(matches!(b.reset_to(&[0.5; 7]), Err(BoxWorldError::BufferLength { argument: "positions", .. })));
    assert!(matches!(b.reset_to(&[1.5; 8]), Err(BoxWorldError::InvalidField { field, .. }) if field == "positions[0]"));

    let field = |config: BoxWorldConfig| match Batch::new(config, bump(), Shaping::None, 1, 0) {
        Err(BoxWorldError::InvalidField { field, .. }) => field,
        other => panic!("expected an invalid field, got {other:?}"),
    };
    let d = BoxWorldConfig::default;
    assert_eq!(field(BoxWorldConfig { horizon: 0, ..d() }), "horizon");
    assert_eq!(field(BoxWorldConfig { noise_std: -0.1, ..d() }), "noise_std");
    assert_eq!(field(BoxWorldConfig { action_limit: 0.0, ..d() }), "action_limit");
    assert_eq!(field(BoxWorldConfig { real_noise_kappa: f32::NAN, ..d() }), "real_noise_kappa");
    assert_eq!(field(BoxWorldConfig { start_lo: vec![0.3, 0.05], ..d() }), "start_hi[0]");
    assert_eq!(field(BoxWorldConfig { start_lo: vec![-0.1, 0.05], ..d() }), "start_lo[0]");
    assert_eq!(field(BoxWorldConfig { time_embedding: TimeEmbedding::Fourier(0), ..d() }), "time_embedding.fourier");
    let goal =
        TaskConfig::GoalDirected { center: [0.9, 0.9], radius: 0.0, progress: 10.0, step_penalty: 0.01, bonus: 20.0 };
    assert_eq!(field(BoxWorldConfig { task: goal, ..d() }), "task.radius");
    assert_eq!(
        field(BoxWorldConfig { monitor: MonitorConfig { band: -1.0, ..Default::default() }, ..d() }),
        "monitor.band"
    );
    match Batch::new(d(), bump(), Shaping::None, 0, 0) {
        Err(BoxWorldError::InvalidField { field, .. }) => assert_eq!(field, "n"),
        other => panic!("{other:?}"),
    }
    let u3 = OracleConfig::Gaussian { center: vec![0.5; 3], sigma: 0.1, amplitude: 1.0 }.build().unwrap();
    assert!(matches!(
        Batch::new(d(), u3, Shaping::None, 1, 0),
        Err(BoxWorldError::OracleDimension { oracle: 3, world: 2 })
    ));
}

#[test]
fn configs_parse_with_spec_defaults() {
    let c: BoxWorldConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(c, BoxWorldConfig::default());
    assert_eq!((c.horizon, c.action_limit, c.noise_std, c.real_noise_kappa), (60, 0.1, 0.01, 0.05));
    assert!(c.bootstraps_at_horizon());
    let c: BoxWorldConfig = serde_json::from_str(
        r#"{"task": {"kind": "goal_directed"}, "time_embedding": {"fourier": 2}, "bootstrap_at_horizon": "auto", "dynamics": "real"}"#,
    )
    .unwrap();
    assert_eq!(c.task, TaskConfig::goal_directed());
    assert_eq!((c.obs_dim(), c.dynamics), (7, Dynamics::Real));
    assert!(!c.bootstraps_at_horizon(), "auto: no bootstrapping with time in the observation");
    let c: BoxWorldConfig =
        serde_json::from_str(r#"{"time_embedding": "linear", "bootstrap_at_horizon": true}"#).unwrap();
    assert!(c.bootstraps_at_horizon());
    for bad in [
        r#"{"horizon_": 60}"#,
        r#"{"task": {"kind": "goal_directed", "radus": 0.1}}"#,
        r#"{"bootstrap_at_horizon": "sometimes"}"#,
        r#"{"monitor": {"bandwidth": 1}}"#,
    ] {
        let err = serde_json::from_str::<BoxWorldConfig>(bad).unwrap_err().to_string();
        assert!(
            err.contains("radus") || err.contains("horizon_") || err.contains("sometimes") || err.contains("bandwidth"),
            "{bad}: {err}"
        );
    }
    let json = serde_json::to_string(&BoxWorldConfig {
        bootstrap_at_horizon: BootstrapAtHorizon::Never,
        ..Default::default()
    })
    .unwrap();
    assert!(json.contains(r#""bootstrap_at_horizon":false"#), "{json}");
    assert_eq!(serde_json::from_str::<BoxWorldConfig>(&json).unwrap().bootstrap_at_horizon, BootstrapAtHorizon::Never);
}

#[test]
fn fourier_time_embedding() {
    let mut out = [0.0; 5];
    TimeEmbedding::Fourier(2).write(0.25, &mut out);
    let expected = [0.25, 1.0, 0.0, 0.0, -1.0];
    for (o, e) in out.iter().zip(expected) {
        assert!((o - e).abs() < 1e-6, "{out:?}");
    }
}

/// A batch restored from a saved state, here in a fresh batch with another seed
/// and after a JSON round trip (what a checkpoint does), steps exactly like the
/// batch that was saved: positions, rewards, flags and finished episodes.
#[test]
fn a_restored_batch_continues_exactly() {
    let config = BoxWorldConfig { dynamics: Dynamics::Real, ..BoxWorldConfig::default() };
    let mut a = batch(config.clone(), ShapingConfig::default(), 5);
    let actions = |k: usize| -> Vec<f32> { (0..10).map(|i| ((i * 7 + k * 3) % 11) as f32 / 50.0 - 0.1).collect() };
    for k in 0..37 {
        a.step(&actions(k)).unwrap();
    }
    let json = serde_json::to_string(&a.state()).unwrap();
    let mut b = Batch::new(config, bump(), ShapingConfig::default().build(2).unwrap(), 5, 99).unwrap();
    b.restore(serde_json::from_str(&json).unwrap()).unwrap();
    assert_eq!(a.obs(), b.obs());
    for k in 37..150 {
        a.step(&actions(k)).unwrap();
        b.step(&actions(k)).unwrap();
        assert_eq!(
            (a.obs(), a.rewards(), a.terminated(), a.truncated()),
            (b.obs(), b.rewards(), b.terminated(), b.truncated())
        );
        assert_eq!(a.episodes(), b.episodes());
    }
    // A state of another size is refused, naming the field.
    let small = batch(BoxWorldConfig::default(), ShapingConfig::default(), 2).state();
    let err = b.restore(small).unwrap_err().to_string();
    assert!(err.contains("state.pos"), "{err}");
    // So is a random stream in xoshiro's one dead state.
    let mut dead = b.state();
    let mut json: serde_json::Value = serde_json::to_value(dead.rng[3]).unwrap();
    json["s"] = serde_json::json!([0, 0, 0, 0]);
    dead.rng[3] = serde_json::from_value(json).unwrap();
    let err = b.restore(dead).unwrap_err().to_string();
    assert!(err.contains("state.rng[3]"), "{err}");
    // And a running episode whose length is not its step count, with nothing changed.
    let before = b.state();
    let mut torn = b.state();
    torn.episode[2].length = torn.t[2] + 1;
    torn.pos[0] = 0.125;
    let err = b.restore(torn).unwrap_err().to_string();
    assert!(err.contains("state.episode[2].length") && err.contains("state.t[2]"), "{err}");
    assert!(b.state() == before, "a refused state changes nothing");
}

#[test]
fn a_drift_moves_every_step_and_can_be_removed() {
    let mut b = batch(quiet(TaskConfig::PureExploration), ShapingConfig::None, 2);
    b.set_drift(Some(Drift::sample(8, |s| Vec2::new(0.02, -0.01) * (1.0 + s.x)).unwrap())).unwrap();
    b.reset_to(&[0.5, 0.5, 0.95, 0.2]).unwrap();
    b.step(&[0.05, 0.0, 0.1, 0.0]).unwrap();
    // d(0.5, 0.5) = (0.03, −0.015); the second reaches the wall at x = 1 (where the
    // table's edge bends the interpolated field a little: compared with it).
    let p = b.positions().to_vec();
    assert!((p[0] - 0.58).abs() < 1e-5 && (p[1] - 0.485).abs() < 1e-5, "{p:?}");
    let d = b.drift().unwrap().at(Vec2::new(0.95, 0.2));
    assert!((d.y + 0.0195).abs() < 2e-4);
    assert!((p[2] - 1.0).abs() < 1e-6 && (p[3] - (0.2 + d.y)).abs() < 1e-6, "{p:?}");
    b.set_drift(None).unwrap();
    b.step(&[0.0, 0.0, 0.0, 0.0]).unwrap();
    assert!((b.positions()[0] - 0.58).abs() < 1e-5);
}

/// A batch of several seeds' environments side by side steps each seed's
/// environments exactly as that seed's own batch does (odd sizes, so the seeds'
/// environments straddle the kernels' groups of 8), and its state splits into
/// theirs.
#[test]
fn a_batch_of_seeds_is_the_seeds_batches_side_by_side() {
    let (config, n, seeds) = (BoxWorldConfig::default(), 11, [3_u64, 90, 4]);
    let shaping = || ShapingConfig::vector_field().build(2).unwrap();
    let mut together = Batch::with_seeds(config.clone(), bump(), shaping(), n, &seeds).unwrap();
    let mut alone: Vec<Batch> =
        seeds.iter().map(|&s| Batch::new(config.clone(), bump(), shaping(), n, s).unwrap()).collect();
    for step in 0..130 {
        let actions: Vec<f32> =
            (0..2 * n * seeds.len()).map(|i| ((i * 7 + step * 13) % 21) as f32 / 100.0 - 0.1).collect();
        together.step(&actions).unwrap();
        for (k, b) in alone.iter_mut().enumerate() {
            b.step(&actions[2 * n * k..2 * n * (k + 1)]).unwrap();
            let od = b.obs_dim();
            assert_eq!(&together.obs()[od * n * k..od * n * (k + 1)], b.obs(), "seed {k}, step {step}");
            assert_eq!(&together.rewards()[n * k..n * (k + 1)], b.rewards());
            assert_eq!(&together.truncated()[n * k..n * (k + 1)], b.truncated());
        }
    }
    let state = together.state();
    let parts: Vec<BatchState> = (0..seeds.len()).map(|k| state.slice(k * n, n)).collect();
    for (part, b) in parts.iter().zip(&alone) {
        assert_eq!(part, &b.state());
    }
    assert_eq!(BatchState::concat(&parts), state);
    assert!(Batch::with_seeds(config, bump(), shaping(), n, &[]).is_err());
}

/// FNV-1a over a trajectory's words.
fn fingerprint(words: &[u32]) -> u64 {
    words.iter().fold(0xcbf2_9ce4_8422_2325, |h, &w| (h ^ u64::from(w)).wrapping_mul(0x0000_0100_0000_01b3))
}

/// The trajectories (observations, rewards, flags and finished episodes' statistics)
/// of a fixed batch and action sequence are pinned: a change to the step's code that
/// changes any bit of them changes every result a config and seed reproduce. (Only
/// IEEE-754 arithmetic is involved, no `libm` function, so the hashes do not depend
/// on the C library either.)
#[test]
fn the_trajectories_are_pinned() {
    let mut got = Vec::new();
    for (task, time_embedding) in
        [(TaskConfig::PureExploration, TimeEmbedding::None), (TaskConfig::goal_directed(), TimeEmbedding::Linear)]
    {
        for dynamics in [Dynamics::Simulator, Dynamics::Real] {
            got.push(fingerprint(&pinned_words(task, dynamics, time_embedding)));
        }
    }
    // Taken from the step before its arrays of episode sums and its AVX2 draw.
    assert_eq!(
        got,
        [0x6292_8919_fc00_c285, 0x7795_0659_5584_b93a, 0x071e_c0d9_e369_7e0f, 0x1cb7_f078_a67c_a301],
        "{got:#018x?}"
    );
}

/// Every observation, reward and flag, and every finished episode's statistics, over
/// 130 steps of a batch of two chunks and a bit, on both threads.
fn pinned_words(task: TaskConfig, dynamics: Dynamics, time_embedding: TimeEmbedding) -> Vec<u32> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    pool.install(|| {
        let n = 2 * ENV_CHUNK + 5;
        let oracle = match task {
            TaskConfig::PureExploration => OracleConfig::pure_exploration(),
            TaskConfig::GoalDirected { .. } => OracleConfig::goal_directed(),
        };
        let config = BoxWorldConfig { task, dynamics, time_embedding, ..Default::default() };
        let shaping = ShapingConfig::vector_field().build(2).unwrap();
        let mut b = Batch::new(config, oracle.build().unwrap(), shaping, n, 5).unwrap();
        let mut words = Vec::new();
        for step in 0..130 {
            let actions: Vec<f32> = (0..2 * n).map(|k| 0.1 * (((k * 7 + step * 3) % 19) as f32 / 9.0 - 1.0)).collect();
            b.step(&actions).unwrap();
            words.extend(b.obs().iter().chain(b.final_obs()).chain(b.rewards()).map(|x| x.to_bits()));
            words.extend(b.terminated().iter().chain(b.truncated()).map(|&f| u32::from(f)));
            for ep in b.episodes().iter().flatten() {
                words.extend([
                    ep.base_return.to_bits(),
                    ep.shaping_return.to_bits(),
                    ep.length,
                    ep.unsafe_transitions,
                    ep.band_transitions,
                    u32::from(ep.terminated),
                ]);
            }
        }
        words
    })
}
