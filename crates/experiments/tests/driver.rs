//! The training driver end to end on a tiny schedule: it learns, evaluates on both
//! dynamics and reports metrics in their ranges.

use boxworld::Dynamics;
use experiments::train::{EvalPoint, EvalPolicy, Experiment, RunConfig, train};

mod common;

/// libtorch's random generator is global to the process: tests that train take
/// turns, so that each run draws from it alone.
fn torch() -> std::sync::MutexGuard<'static, ()> {
    static TORCH: std::sync::Mutex<()> = std::sync::Mutex::new(());
    TORCH.lock().unwrap_or_else(|e| e.into_inner())
}

/// The tests' tiny pure-exploration run, with seed 1 and an evaluation every 60
/// updates.
fn tiny(shaping: &str) -> RunConfig {
    let mut run = common::tiny(shaping, false);
    (run.train.seed, run.train.eval_every_updates) = (1, 60);
    run
}

#[test]
fn a_tiny_run_trains_and_evaluates() {
    let _torch = torch();
    for shaping in ["vector_field", "state_intrinsic"] {
        let experiment = Experiment::new(&tiny(shaping)).unwrap();
        let mut seen = 0;
        let mut trained = train(&experiment, tch::Device::Cpu, &mut |_: &EvalPoint| seen += 1, None).unwrap();
        assert_eq!(trained.sac.updates(), 60, "updates after the warm-up: (480 − 240) / 4 steps × 1");
        assert_eq!((seen, trained.curve.len(), trained.env_steps, trained.stopped), (1, 1, 480, false));
        for (dynamics, policy) in [Dynamics::Simulator, Dynamics::Real]
            .into_iter()
            .flat_map(|d| [(d, EvalPolicy::Deterministic), (d, EvalPolicy::Stochastic)])
        {
            let experiments::train::Evaluation { summary, episodes, states, steps } =
                experiment.evaluate(&mut trained.sac, dynamics, policy).unwrap();
            assert_eq!((summary.episodes, episodes.len(), states.len()), (3, 3, 3));
            assert!(states.iter().all(|s| s.len() == 61), "pure exploration: every episode runs the 60-step horizon");
            assert!((0.0..=1.0).contains(&summary.coverage) && (0.0..=1.0).contains(&summary.unsafe_rate));
            assert_eq!(summary.success_rate, 0.0);
            // The transitions as stepped: one per move, the horizon flagged on the last.
            for (st, s) in steps.iter().zip(&states) {
                assert_eq!(st.len() + 1, s.len());
                assert!(st.iter().all(|x| !x.terminated) && st.iter().rev().skip(1).all(|x| !x.truncated));
                assert!(st.last().unwrap().truncated, "the 60th step ends the episode at the horizon");
                assert!(st.iter().any(|x| x.shaping != 0.0), "the design's shaping reward is recorded");
            }
        }
        // The deterministic policy is a function of the state: two evaluations agree.
        let mut again = |policy| experiment.evaluate(&mut trained.sac, Dynamics::Simulator, policy).unwrap().states;
        assert_eq!(again(EvalPolicy::Deterministic), again(EvalPolicy::Deterministic));
        assert_ne!(
            again(EvalPolicy::Stochastic),
            again(EvalPolicy::Deterministic),
            "a sampled policy moves differently"
        );
    }
}

#[test]
fn shipped_run_configs_parse() {
    let configs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let mut seen = 0;
    for profile in ["default", "flow", "paper"] {
        for scenario in ["pure-exploration", "goal-directed"] {
            for design in ["vector-field", "state-intrinsic"] {
                let run = RunConfig::from_profile(&configs.join(profile).join(scenario), design)
                    .unwrap_or_else(|e| panic!("{e}"));
                run.learner.validate().unwrap();
                run.env.validate().unwrap();
                run.oracle.build().unwrap();
                run.shaping.build(2).unwrap();
                seen += 1;
            }
        }
    }
    assert_eq!(seen, 12);
    assert!(serde_json::from_str::<RunConfig>(r#"{"oracle": {"kind": "gaussian", "center": [0.5, 0.5], "sigma": 0.1}, "shaping": {"kind": "none"}, "trian": {}}"#).is_err());
}

/// The flow profile is the default profile with the flow actor: nothing else may
/// drift between the two, but for pure exploration's length, 60 000 env steps
/// instead of 90 000. Its flow has 4 blocks, of width 128 in pure exploration
/// and 256 in the goal-directed scenario (the settings under which a flow run
/// is safe on every seed run, and pure exploration's fits its time budget,
/// `docs/reproduction.md`).
#[test]
fn the_flow_profile_differs_from_the_default_only_in_the_actor() {
    let configs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let read = |profile: &str, scenario: &str, design: &str| -> RunConfig {
        RunConfig::from_profile(&configs.join(profile).join(scenario), design).unwrap()
    };
    for (scenario, width) in [("pure-exploration", 128), ("goal-directed", 256)] {
        for design in ["vector-field", "state-intrinsic"] {
            let (default, flow) = (read("default", scenario, design), read("flow", scenario, design));
            match &flow.learner.actor {
                sac_flow::ActorConfig::Flow(shape) => {
                    assert_eq!((shape.blocks, shape.hidden), (4, width), "{scenario}/{design}: the flow's shape")
                }
                other => panic!("{scenario}/{design}: the flow profile's actor is {other:?}"),
            }
            let mut same = flow.clone();
            same.learner.actor = default.learner.actor.clone();
            if scenario == "pure-exploration" {
                assert_eq!((flow.train.env_steps, default.train.env_steps), (60_000, 90_000));
                same.train.env_steps = default.train.env_steps;
            }
            assert_eq!(
                same, default,
                "{scenario}/{design}: the flow profile differs from the default in more than the actor"
            );
        }
    }
}

/// An experiment is built once from its config, and a level set that does not
/// exist is refused then, naming the field, before anything trains.
#[test]
fn an_experiment_refuses_a_level_set_that_does_not_exist() {
    let mut run = tiny("vector_field");
    let experiment = Experiment::new(&run).unwrap();
    assert_eq!(experiment.config(), &run.clone().resolved().unwrap(), "the resolved config");
    assert!(!experiment.metrics().unwrap().level_set_samples().is_empty());
    if let shaping::ShapingConfig::VectorField { u_mid, .. } = &mut run.shaping {
        *u_mid = 2.0;
    }
    let err = Experiment::new(&run).expect_err("no level set at U = 2");
    assert!(err.to_string().contains("shaping.u_mid") && err.to_string().contains("empty"), "{err}");
}

/// A reward scale that overflows the critic's loss stops the run at once, with
/// its cause, instead of training on infinities.
#[test]
fn a_diverging_run_stops_with_its_cause() {
    let _torch = torch();
    let mut run = tiny("vector_field");
    if let shaping::ShapingConfig::VectorField { k_rot, .. } = &mut run.shaping {
        *k_rot = 1e38;
    }
    let err = Experiment::new(&run)
        .and_then(|e| train(&e, tch::Device::Cpu, &mut |_: &EvalPoint| {}, None))
        .err()
        .expect("must diverge");
    assert!(matches!(err, experiments::train::RunError::Diverged { updates: 1, .. }), "{err}");
    assert!(err.to_string().contains("shaping.k_rot"), "{err}");
}

/// The linear schedule changes the run (its learning rates fall to zero) and
/// stays deterministic.
#[test]
fn a_linear_learning_rate_schedule_takes_effect_and_is_deterministic() {
    let _torch = torch();
    let mut run = tiny("vector_field");
    let obs = [0.3_f32, 0.4, 0.6, 0.5];
    let trained = |run: &RunConfig| {
        train(&Experiment::new(run).unwrap(), tch::Device::Cpu, &mut |_: &EvalPoint| {}, None).unwrap()
    };
    let constant = trained(&run).sac.act(&obs, true).unwrap();
    run.train.lr_schedule = experiments::train::LrSchedule::Linear;
    let mut a = trained(&run);
    let mut b = trained(&run);
    assert_eq!(a.sac.updates(), 60);
    let (a, b) = (a.sac.act(&obs, true).unwrap(), b.sac.act(&obs, true).unwrap());
    assert_eq!(a, b, "the same seed gives the same policy");
    assert_ne!(a, constant, "the schedule changed the updates");
}

/// Several seeds trained as one batch (on one thread, or spread over two) are
/// the seeds trained alone: the same curves, the same learners bit for bit
/// (parameters, temperature, counters), and the same evaluation afterwards. Both designs, with periodic checkpoints
/// and a learning-rate schedule, so every part of the driver's state takes part.
#[test]
fn a_batch_of_seeds_trains_each_seed_as_it_trains_alone() {
    use experiments::train::{LrSchedule, Member, train_batch};
    let _torch = torch();
    // As `frontier-reproduce` runs: one libtorch thread (per group of seeds).
    tch::set_num_threads(1);
    for shaping in ["vector_field", "state_intrinsic"] {
        let seeded = |seed: u64| {
            let mut run = tiny(shaping);
            (run.train.seed, run.learner.seed) = (seed, seed);
            run.train.lr_schedule = LrSchedule::Linear;
            // Three updates a step, which a team shares out over its threads.
            run.train.updates_per_step = 3;
            run.train.eval_every_updates = 20;
            Experiment::new(&run).unwrap()
        };
        let seeds = [5_u64, 0, 12];
        let experiments: Vec<Experiment> = seeds.iter().map(|&s| seeded(s)).collect();
        let mut seen = vec![Vec::new(); seeds.len()];
        let mut observers: Vec<_> =
            seen.iter_mut().map(|v: &mut Vec<EvalPoint>| move |p: &EvalPoint| v.push(*p)).collect();
        let members = experiments
            .iter()
            .zip(&mut observers)
            .map(|(experiment, observer)| Member { experiment, observer, resume: None })
            .collect();
        // The vector field's seeds on two threads (a group each, their updates
        // moving between the threads), the baseline's as one batch on one.
        let threads = if shaping == "vector_field" { 2 } else { 1 };
        let batched = train_batch(members, tch::Device::Cpu, threads).unwrap();
        drop(observers);
        for (k, (mut together, experiment)) in batched.into_iter().zip(&experiments).enumerate() {
            let mut alone = train(experiment, tch::Device::Cpu, &mut |_: &EvalPoint| {}, None).unwrap();
            assert_eq!(together.curve, alone.curve, "{shaping}, seed {}: the curves differ", seeds[k]);
            assert_eq!(seen[k], alone.curve, "the observer saw the run's own evaluations");
            assert_eq!((together.sac.updates(), together.sac.alpha(0)), (alone.sac.updates(), alone.sac.alpha(0)));
            assert_eq!(together.sac.seeds(), &[seeds[k]]);
            let policy = experiments::train::EvalPolicy::Stochastic;
            let (a, b) = (
                experiment.evaluate(&mut together.sac, Dynamics::Simulator, policy).unwrap(),
                experiment.evaluate(&mut alone.sac, Dynamics::Simulator, policy).unwrap(),
            );
            assert_eq!(a.states, b.states, "{shaping}, seed {}: the trained policies act differently", seeds[k]);
        }
    }
}

/// Runs that differ in more than their seeds are refused before any step.
#[test]
fn a_batch_refuses_runs_that_differ_beyond_their_seeds() {
    use experiments::train::{Member, train_batch};
    let _torch = torch();
    let a = Experiment::new(&tiny("vector_field")).unwrap();
    let b = Experiment::new(&tiny("state_intrinsic")).unwrap();
    let (mut oa, mut ob) = (|_: &EvalPoint| {}, |_: &EvalPoint| {});
    let members = vec![
        Member { experiment: &a, observer: &mut oa, resume: None },
        Member { experiment: &b, observer: &mut ob, resume: None },
    ];
    let err = train_batch(members, tch::Device::Cpu, 1).err().expect("refused").to_string();
    assert!(err.contains("run 1") && err.contains("more than its seeds"), "{err}");
}

/// The final evaluation on the simulator is the periodic one when that fell on the
/// last update: kept from training, it is what a fresh evaluation gives.
#[test]
fn the_periodic_evaluation_at_the_last_update_is_the_final_one() {
    let _torch = torch();
    for (every, kept) in [(30, true), (25, false)] {
        let mut run = tiny("vector_field");
        run.train.eval_every_updates = every;
        let experiment = Experiment::new(&run).unwrap();
        let mut trained = train(&experiment, tch::Device::Cpu, &mut |_: &EvalPoint| {}, None).unwrap();
        assert_eq!(trained.curve.last().unwrap().updates, if kept { 60 } else { 50 });
        assert_eq!(trained.last_eval.is_some(), kept, "every {every} updates");
        if let Some(last) = trained.last_eval.take() {
            let fresh = experiment.evaluate(&mut trained.sac, Dynamics::Simulator, EvalPolicy::Deterministic).unwrap();
            assert_eq!((last.summary, &last.states), (fresh.summary, &fresh.states));
            assert_eq!(last.steps, fresh.steps);
        }
    }
}
