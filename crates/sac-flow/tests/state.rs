//! Checkpoints, determinism, batches of agents, the replay buffer and bad input.

use std::sync::Mutex;

use sac_flow::*;
use tch::Device;

static TORCH_RNG: Mutex<()> = Mutex::new(());

fn lock() -> std::sync::MutexGuard<'static, ()> {
    TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner())
}

fn config(actor: ActorConfig) -> SacConfig {
    SacConfig {
        actor,
        critic_hidden: 32,
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        alpha_lr: 1e-3,
        tau: 0.01,
        batch_size: 64,
        ..SacConfig::paper()
    }
}

fn flow() -> ActorConfig {
    ActorConfig::Flow(FlowConfig { blocks: 3, hidden: 32, embed: 8, linear_init: LinearInit::RandomOrthogonal })
}

fn filled_replay(seed: u64) -> ReplayBuffer {
    let mut replay = ReplayBuffer::new(1000, 3, 2, seed).unwrap();
    let n = 500;
    let obs: Vec<f32> = (0..3 * n).map(|k| ((k * 37 % 101) as f32) / 101.0).collect();
    let actions: Vec<f32> = (0..2 * n).map(|k| ((k * 53 % 97) as f32) / 485.0 - 0.1).collect();
    let rewards: Vec<f32> = (0..n).map(|k| (k % 7) as f32 / 7.0).collect();
    let next: Vec<f32> = obs.iter().map(|x| x * 0.9).collect();
    let term: Vec<bool> = (0..n).map(|k| k % 13 == 0).collect();
    let trunc: Vec<bool> = (0..n).map(|k| k % 17 == 0).collect();
    replay.push_batch(&obs, &actions, &rewards, &next, &term, &trunc).unwrap();
    replay
}

fn trained(actor: ActorConfig, updates: usize) -> Sac {
    trained_with(config(actor), updates)
}

/// A learner of `config` after `updates` updates on the same replay buffer.
fn trained_with(config: SacConfig, updates: usize) -> Sac {
    let mut sac = Sac::new(config, 3, 2, Device::Cpu).unwrap();
    let mut replay = filled_replay(1);
    for _ in 0..updates {
        let b = replay.sample(64, Device::Cpu).unwrap();
        sac.update(&b);
    }
    sac
}

fn parameters(sac: &Sac) -> Vec<(String, Vec<f32>)> {
    let mut out = Vec::new();
    for (k, vs) in sac.stores().iter().enumerate() {
        let mut vars: Vec<_> = vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        for (name, t) in vars {
            out.push((format!("{k}/{name}"), Vec::<f32>::try_from(t.flatten(0, -1)).unwrap()));
        }
    }
    out
}

#[test]
fn the_same_seed_gives_the_same_parameters() {
    let _g = lock();
    for actor in [flow(), ActorConfig::Gaussian { hidden: 32 }] {
        let a = parameters(&trained(actor.clone(), 25));
        let b = parameters(&trained(actor.clone(), 25));
        assert!(a == b, "two runs with one seed differ");
        // Another seed, trained the same way, ends elsewhere.
        let mut other = config(actor);
        other.seed = 1;
        assert!(parameters(&trained_with(other, 25)) != a, "another seed gives the same parameters");
    }
}

/// Trains `first` updates, checkpoints learner and replay buffer, and trains
/// `then` more, once straight on and once from the loaded checkpoint (after
/// libtorch's generator was disturbed): the two learners must agree bit for bit,
/// in parameters, optimiser state and stochastic actions.
#[test]
fn a_loaded_checkpoint_continues_exactly_like_the_uninterrupted_learner() {
    let _g = lock();
    let dir = tempfile::tempdir().unwrap();
    for actor in [flow(), ActorConfig::Gaussian { hidden: 32 }] {
        let mut cfg = config(actor);
        cfg.max_grad_norm = Some(0.5);
        let mut sac = Sac::new(cfg, 3, 2, Device::Cpu).unwrap();
        let mut replay = filled_replay(7);
        let obs: Vec<f32> = (0..30).map(|k| k as f32 / 30.0).collect();
        let run = |sac: &mut Sac, replay: &mut ReplayBuffer, n: usize| {
            for _ in 0..n {
                let b = replay.sample(64, Device::Cpu).unwrap();
                sac.update(&b);
                sac.act(&obs, false).unwrap();
            }
        };
        run(&mut sac, &mut replay, 7);
        sac.save(&dir.path().join("sac")).unwrap();
        replay.save(&dir.path().join("sac")).unwrap();
        run(&mut sac, &mut replay, 9);
        tch::manual_seed(12345);
        let _ = tch::Tensor::randn([100], (tch::Kind::Float, Device::Cpu));
        let mut resumed = Sac::load(&dir.path().join("sac"), Device::Cpu).unwrap();
        let mut resumed_replay = ReplayBuffer::load(&dir.path().join("sac")).unwrap();
        assert_eq!((resumed.updates(), resumed.samples()), (7, 7));
        run(&mut resumed, &mut resumed_replay, 9);
        assert!(parameters(&sac) == parameters(&resumed), "the continued learner drifted from the uninterrupted one");
        assert_eq!(sac.act(&obs, false).unwrap(), resumed.act(&obs, false).unwrap());
        let b = (replay.sample(8, Device::Cpu).unwrap(), resumed_replay.sample(8, Device::Cpu).unwrap());
        assert!(b.0.obs.equal(&b.1.obs), "the replay buffers sample the same transitions");
    }
}

/// Two Adam steps on `f(θ) = Σ θ²/2` (gradient `θ`), against Algorithm 1 of
/// Kingma & Ba written out in `f64`.
#[test]
fn adam_takes_the_steps_of_algorithm_1() {
    let _g = lock();
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let theta = vs.root().var_copy("theta", &tch::Tensor::from_slice(&[1.0_f32, -2.0, 0.5]));
    let mut adam = Adam::new(&vs, 0.1);
    let mut expected = [1.0_f64, -2.0, 0.5];
    let (mut m, mut v) = ([0.0_f64; 3], [0.0_f64; 3]);
    for t in 1..=2 {
        let loss = (&theta * &theta).sum(tch::Kind::Float) * 0.5;
        adam.minimize(&loss, None);
        for k in 0..3 {
            let g = expected[k];
            m[k] = 0.9 * m[k] + 0.1 * g;
            v[k] = 0.999 * v[k] + 0.001 * g * g;
            let (mh, vh) = (m[k] / (1.0 - 0.9_f64.powi(t)), v[k] / (1.0 - 0.999_f64.powi(t)));
            expected[k] -= 0.1 * mh / (vh.sqrt() + 1e-8);
        }
    }
    let got = Vec::<f32>::try_from(&theta).unwrap();
    for (g, e) in got.iter().zip(expected) {
        assert!((f64::from(*g) - e).abs() < 1e-6, "{got:?} vs {expected:?}");
    }
    assert_eq!(adam.steps(), 2);
}

#[test]
fn checkpoints_round_trip_bit_identically() {
    let _g = lock();
    let dir = tempfile::tempdir().unwrap();
    for actor in [flow(), ActorConfig::Gaussian { hidden: 32 }] {
        let mut sac = trained(actor, 10);
        let path = dir.path().join("ckpt");
        sac.save(&path).unwrap();
        // Saving again overwrites the files in place and adds nothing beside them.
        sac.save(&path).unwrap();
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("ckpt")]);
        let mut loaded = Sac::load(&path, Device::Cpu).unwrap();
        let obs: Vec<f32> = (0..30).map(|k| k as f32 / 30.0).collect();
        assert_eq!(sac.act(&obs, true).unwrap(), loaded.act(&obs, true).unwrap());
        assert_eq!(parameters(&sac), parameters(&loaded));
        assert_eq!(loaded.updates(), 10);
        assert_eq!(loaded.config(), sac.config());
    }
}

#[test]
fn corrupt_or_mismatched_checkpoints_are_errors_that_name_the_file() {
    let _g = lock();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ckpt");
    trained(ActorConfig::Gaussian { hidden: 32 }, 2).save(&path).unwrap();

    // Truncated weights.
    let actor = path.join("actor.safetensors");
    let bytes = std::fs::read(&actor).unwrap();
    std::fs::write(&actor, &bytes[..bytes.len() / 2]).unwrap();
    let err = Sac::load(&path, Device::Cpu).unwrap_err().to_string();
    assert!(err.contains("actor.safetensors"), "{err}");
    std::fs::write(&actor, &bytes).unwrap();
    Sac::load(&path, Device::Cpu).unwrap();

    // A manifest for another network shape.
    let manifest = path.join("sac.json");
    let text = std::fs::read_to_string(&manifest).unwrap();
    std::fs::write(&manifest, text.replace("\"hidden\": 32", "\"hidden\": 48")).unwrap();
    let err = Sac::load(&path, Device::Cpu).unwrap_err().to_string();
    assert!(err.contains("actor.safetensors") && err.contains("another network shape"), "{err}");

    // A broken manifest, and a missing one.
    std::fs::write(&manifest, "{ not json").unwrap();
    let err = Sac::load(&path, Device::Cpu).unwrap_err().to_string();
    assert!(err.contains("sac.json"), "{err}");
    std::fs::remove_file(&manifest).unwrap();
    let err = Sac::load(&path, Device::Cpu).unwrap_err().to_string();
    assert!(err.contains("sac.json"), "{err}");
    let err = Sac::load(&dir.path().join("nowhere"), Device::Cpu).unwrap_err().to_string();
    assert!(err.contains("nowhere"), "{err}");
}

#[test]
fn replay_keeps_terminated_and_truncated_apart_and_wraps() {
    let mut replay = ReplayBuffer::new(4, 1, 1, 0).unwrap();
    assert!(matches!(replay.sample(8, Device::Cpu), Err(SacError::EmptyBuffer { .. })));
    for k in 0..6 {
        let x = k as f32;
        replay.push_batch(&[x], &[x / 100.0], &[x], &[x + 0.5], &[k == 4], &[k == 5]).unwrap();
    }
    assert_eq!(replay.len(), 4, "capacity 4: the two oldest were overwritten");
    let b = replay.sample(256, Device::Cpu).unwrap();
    assert_eq!(b.shape(), (1, 256), "one agent's minibatch");
    let flat = |t: &tch::Tensor| Vec::<f32>::try_from(t.flatten(0, -1)).unwrap();
    let (obs, rewards, next) = (flat(&b.obs), flat(&b.rewards), flat(&b.next_obs));
    let (term, trunc) = (flat(&b.terminated), flat(&b.truncated));
    let mut seen = std::collections::BTreeSet::new();
    for k in 0..256 {
        assert!(obs[k] >= 2.0, "an overwritten transition was sampled");
        assert_eq!(rewards[k], obs[k]);
        assert_eq!(next[k], obs[k] + 0.5);
        assert_eq!(term[k], f32::from(u8::from(obs[k] == 4.0)));
        assert_eq!(trunc[k], f32::from(u8::from(obs[k] == 5.0)));
        seen.insert(obs[k] as i32);
    }
    assert_eq!(seen.into_iter().collect::<Vec<_>>(), vec![2, 3, 4, 5]);
}

#[test]
fn bad_input_is_an_error() {
    let _g = lock();
    let mut replay = ReplayBuffer::new(10, 2, 2, 0).unwrap();
    let err = replay.push_batch(&[0.0; 2], &[f32::NAN, 0.0], &[0.0], &[0.0; 2], &[false], &[false]).unwrap_err();
    assert!(matches!(err, SacError::NonFinite { argument: "actions", index: 0, .. }), "{err}");
    let err = replay.push_batch(&[0.0; 3], &[0.0; 2], &[0.0], &[0.0; 2], &[false], &[false]).unwrap_err();
    assert!(matches!(err, SacError::BufferLength { argument: "obs", expected: 2, got: 3 }), "{err}");
    assert!(replay.is_empty(), "nothing is stored from a rejected batch");
    for (field, (capacity, obs_dim, act_dim)) in
        [("capacity", (0, 2, 2)), ("obs_dim", (4, 0, 2)), ("act_dim", (4, 2, 0))]
    {
        let err = ReplayBuffer::new(capacity, obs_dim, act_dim, 0).err();
        assert!(matches!(&err, Some(SacError::InvalidField { field: f, .. }) if f == field), "{field}: {err:?}");
    }

    let mut sac = Sac::new(config(ActorConfig::Gaussian { hidden: 16 }), 2, 2, Device::Cpu).unwrap();
    assert!(matches!(sac.act(&[0.0, f32::INFINITY], true), Err(SacError::NonFinite { argument: "obs", index: 1, .. })));
    assert!(matches!(sac.act(&[0.0; 3], true), Err(SacError::BufferLength { argument: "obs", .. })));
    assert_eq!(sac.act(&[], true).unwrap(), Vec::<f32>::new());

    let field = |c: SacConfig| match Sac::new(c, 2, 2, Device::Cpu) {
        Err(SacError::InvalidField { field, .. }) => field,
        other => panic!("expected an invalid field, got {other:?}"),
    };
    assert_eq!(field(SacConfig { gamma: 1.5, ..SacConfig::paper() }), "gamma");
    assert_eq!(field(SacConfig { tau: 0.0, ..SacConfig::paper() }), "tau");
    assert_eq!(field(SacConfig { actor_lr: -1.0, ..SacConfig::paper() }), "actor_lr");
    assert_eq!(field(SacConfig { batch_size: 0, ..SacConfig::paper() }), "batch_size");
    assert_eq!(
        field(SacConfig {
            actor: ActorConfig::Flow(FlowConfig { blocks: 0, hidden: 8, embed: 8, linear_init: LinearInit::Identity }),
            ..SacConfig::paper()
        }),
        "actor.blocks"
    );
    assert!(parse_device("tpu").is_err());
    for bad in ["cuda:", "cuda:x", "cuda:-1"] {
        let err = parse_device(bad).unwrap_err().to_string();
        assert!(err.contains("cuda:N") && err.contains(bad), "{err}");
    }
    if !tch::Cuda::is_available() {
        let err = parse_device("cuda:1").unwrap_err().to_string();
        // No GPU, no backend, or a backend whose CUDA libraries are not installed.
        assert!(
            err.contains("sees no GPU") || err.contains("no CUDA backend") || err.contains("cannot be loaded"),
            "{err}"
        );
    }
    assert_eq!(parse_device("cpu").unwrap(), Device::Cpu);
}

#[test]
fn config_defaults_are_table_1_and_every_field_is_json() {
    let c = SacConfig::paper();
    assert_eq!((c.actor_lr, c.critic_lr, c.alpha_lr), (1e-6, 5e-4, 2e-3));
    assert_eq!((c.gamma, c.tau, c.max_grad_norm), (0.99, 1e-4, Some(30.0)));
    assert_eq!((c.batch_size, c.replay_capacity, c.action_limit), (256, 1_000_000, 0.1));
    assert_eq!((c.target_entropy, c.initial_alpha, c.base_std), (-8.0, 0.1, 1.0));
    assert!(matches!(c.actor, ActorConfig::Flow(FlowConfig { blocks: 32, hidden: 256, .. })));
    assert_eq!(serde_json::from_str::<SacConfig>("{}").unwrap(), c);
    let json = serde_json::to_string(&c).unwrap();
    assert_eq!(serde_json::from_str::<SacConfig>(&json).unwrap(), c);
    let custom: SacConfig = serde_json::from_str(
        r#"{"actor": {"kind": "flow", "blocks": 64}, "tau": 0.005, "bootstrap_at_horizon": false}"#,
    )
    .unwrap();
    assert!(matches!(custom.actor, ActorConfig::Flow(FlowConfig { blocks: 64, hidden: 256, embed: 64, .. })));
    assert!(!custom.bootstrap_at_horizon);
    assert_eq!(c.entropy_of, EntropyUnits::Normalized);
    let scaled: SacConfig = serde_json::from_str(r#"{"entropy_of": "scaled"}"#).unwrap();
    assert_eq!(scaled.entropy_of, EntropyUnits::Scaled);
    assert!(
        serde_json::from_str::<SacConfig>(r#"{"entropy_of": "pre_squash"}"#)
            .unwrap_err()
            .to_string()
            .contains("unknown variant")
    );
    let unclipped: SacConfig = serde_json::from_str(r#"{"max_grad_norm": null, "temperature_loss": "alpha"}"#).unwrap();
    assert_eq!((unclipped.max_grad_norm, unclipped.temperature_loss), (None, TemperatureLoss::Alpha));
    unclipped.validate().unwrap();
    let err = serde_json::from_str::<SacConfig>(r#"{"max_grad_norm": -1.0}"#).unwrap().validate().err();
    assert!(matches!(&err, Some(SacError::InvalidField { field, .. }) if field == "max_grad_norm"), "{err:?}");
    for bad in [r#"{"taus": 1}"#, r#"{"actor": {"kind": "flow", "layers": 3}}"#, r#"{"actor": {"kind": "diffusion"}}"#]
    {
        assert!(serde_json::from_str::<SacConfig>(bad).is_err(), "{bad}");
    }
}

/// Building a learner flushes denormals on the thread that builds it (and so
/// trains with it): the test never calls `flush_denormals` itself.
#[test]
fn denormals_are_flushed_on_the_learner_thread() {
    let _g = lock();
    std::thread::spawn(|| {
        let tiny = std::hint::black_box(1e-39_f32);
        assert!(tiny * std::hint::black_box(1.0_f32) != 0.0, "a new thread starts with denormals on");
        let _sac = Sac::new(config(ActorConfig::Gaussian { hidden: 8 }), 3, 2, Device::Cpu).unwrap();
        let tiny = std::hint::black_box(1e-39_f32);
        #[cfg(target_arch = "x86_64")]
        assert_eq!(tiny * std::hint::black_box(1.0_f32), 0.0, "the learner's thread flushes denormals");
    })
    .join()
    .unwrap();
}

/// The agents of a batch are the single learners of their seeds: agent `k` of
/// `Sac::batch` starts from the parameters of `Sac::new` with its seed and, fed
/// the same minibatches, takes the same updates and draws the same actions. Each
/// agent samples its own replay buffer here, so this also checks that no agent's
/// result depends on another's data. On the CPU the agreement is exact (the
/// batched kernels compute each agent's slice as the single learner's kernels
/// do); the assertion allows float tolerance, the bound the learner promises.
#[test]
fn each_agent_of_a_batch_is_the_single_learner_of_its_seed() {
    let _g = lock();
    let seeds = [4_u64, 9, 2];
    for actor in [flow(), ActorConfig::Gaussian { hidden: 32 }] {
        let mut cfg = config(actor);
        cfg.max_grad_norm = Some(0.5);
        let mut batch = Sac::batch(cfg.clone(), &seeds, 3, 2, Device::Cpu).unwrap();
        let mut replays: Vec<ReplayBuffer> = seeds.iter().map(|&s| filled_replay(100 + s)).collect();
        let obs: Vec<f32> = (0..3 * 10).map(|k| k as f32 / 30.0).collect();
        let all_obs: Vec<f32> = obs.iter().copied().cycle().take(seeds.len() * obs.len()).collect();
        let mut batch_stats = Vec::new();
        let mut batch_actions = Vec::new();
        for _ in 0..12 {
            let parts: Vec<Minibatch> = replays.iter_mut().map(|r| r.sample(64, Device::Cpu).unwrap()).collect();
            batch_stats.push(batch.update(&Minibatch::concat(&parts)));
            batch_actions.push(batch.act(&all_obs, false).unwrap());
        }
        assert_eq!(batch.agents(), 3);
        assert_eq!(batch.seeds(), &seeds);
        let batched = parameters(&batch);
        for (k, &seed) in seeds.iter().enumerate() {
            let mut single = Sac::new(SacConfig { seed, ..cfg.clone() }, 3, 2, Device::Cpu).unwrap();
            let mut replay = filled_replay(100 + seed);
            for (stats, actions) in batch_stats.iter().zip(&batch_actions) {
                let s = single.update(&replay.sample(64, Device::Cpu).unwrap())[0];
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-5 * (1.0 + b.abs());
                assert!(
                    close(stats[k].critic_loss, s.critic_loss) && close(stats[k].alpha, s.alpha),
                    "agent {k}: {:?} vs {s:?}",
                    stats[k]
                );
                let a = single.act(&obs, false).unwrap();
                let mine = &actions[k * a.len()..(k + 1) * a.len()];
                assert!(mine.iter().zip(&a).all(|(x, y)| (x - y).abs() <= 1e-6), "agent {k}'s actions");
            }
            for ((name, all), (single_name, one)) in batched.iter().zip(parameters(&single)) {
                assert_eq!(name, &single_name);
                let mine = &all[k * one.len()..(k + 1) * one.len()];
                let err = mine.iter().zip(&one).map(|(x, y)| (x - y).abs()).fold(0.0_f32, f32::max);
                assert!(err <= 1e-6, "agent {k}, `{name}`: differs from its single learner by {err}");
            }
        }
    }
}

/// A batch saves one checkpoint per agent, in the single learner's format:
/// loading them one by one or as a batch continues every agent exactly.
#[test]
fn a_batch_checkpoints_agent_by_agent() {
    let _g = lock();
    let dir = tempfile::tempdir().unwrap();
    let seeds = [3_u64, 8];
    let mut batch = Sac::batch(config(ActorConfig::Gaussian { hidden: 32 }), &seeds, 3, 2, Device::Cpu).unwrap();
    let mut replays: Vec<ReplayBuffer> = seeds.iter().map(|&s| filled_replay(s)).collect();
    let step = |sac: &mut Sac, replays: &mut [ReplayBuffer]| {
        let parts: Vec<Minibatch> = replays.iter_mut().map(|r| r.sample(64, Device::Cpu).unwrap()).collect();
        sac.update(&Minibatch::concat(&parts))
    };
    for _ in 0..5 {
        step(&mut batch, &mut replays);
    }
    let dirs: Vec<_> = (0..2).map(|k| dir.path().join(format!("agent-{k}"))).collect();
    for (k, d) in dirs.iter().enumerate() {
        batch.save_agent(k, d).unwrap();
        replays[k].save(d).unwrap();
    }
    let err = batch.save_agent(2, &dir.path().join("x")).unwrap_err().to_string();
    assert!(err.contains("agent"), "{err}");
    // Agent 1 alone, as a single learner, has agent 1's seed and counters.
    let one = Sac::load(&dirs[1], Device::Cpu).unwrap();
    assert_eq!((one.agents(), one.seeds(), one.updates()), (1, &[8_u64][..], 5));
    let mut resumed = Sac::load_batch(&[dirs[0].as_path(), dirs[1].as_path()], Device::Cpu).unwrap();
    let mut resumed_replays: Vec<ReplayBuffer> = dirs.iter().map(|d| ReplayBuffer::load(d).unwrap()).collect();
    for _ in 0..4 {
        let (a, b) = (step(&mut batch, &mut replays), step(&mut resumed, &mut resumed_replays));
        assert_eq!(a, b);
    }
    assert!(parameters(&batch) == parameters(&resumed), "the resumed batch drifted");
    // Checkpoints of different learners do not make a batch.
    let other = dir.path().join("other");
    Sac::new(SacConfig { critic_lr: 5e-3, ..config(ActorConfig::Gaussian { hidden: 32 }) }, 3, 2, Device::Cpu)
        .unwrap()
        .save(&other)
        .unwrap();
    let err = Sac::load_batch(&[dirs[0].as_path(), other.as_path()], Device::Cpu).unwrap_err().to_string();
    assert!(err.contains("other") && err.contains("not the same learner"), "{err}");
}

/// Every agent's learner, one agent each, and their parameters.
fn agents_of(learners: Vec<Sac>) -> Vec<Vec<(String, Vec<f32>)>> {
    learners.into_iter().flat_map(|l| l.split().unwrap()).map(|a| parameters(&a)).collect()
}

/// A team spreads a batch's agents over threads and changes no number: its
/// updates, sampled actions and parameters are the one-thread batch's, bit for
/// bit, for both actors, whether its groups are one per thread or one per agent
/// with the updates shared out (an agent's updates moving between threads), and when
/// regrouped part-way it goes on exactly as well.
#[test]
fn a_team_on_threads_computes_what_one_batch_computes() {
    let _g = lock();
    // One libtorch thread, as a team runs each group: more would split the
    // products' sums by the batch's size, so the one batch of six would no
    // longer be its agents side by side.
    tch::set_num_threads(1);
    let seeds = [4_u64, 9, 2, 7, 1, 5];
    for actor in [flow(), ActorConfig::Gaussian { hidden: 32 }] {
        let mut cfg = config(actor);
        cfg.max_grad_norm = Some(0.5);
        let mut batch = Sac::batch(cfg.clone(), &seeds, 3, 2, Device::Cpu).unwrap();
        let mut team = Team::new(cfg.clone(), &seeds, 3, 3, 2, Device::Cpu).unwrap();
        let sizes: Vec<usize> = team.groups().iter().map(Sac::agents).collect();
        assert_eq!((sizes.as_slice(), team.threads()), ([2, 2, 2].as_slice(), 3));
        assert_eq!(team.seeds(), seeds);
        let replays = || -> Vec<ReplayBuffer> { seeds.iter().map(|&s| filled_replay(100 + s)).collect() };
        let (mut for_batch, mut for_team) = (replays(), replays());
        let obs: Vec<f32> = (0..seeds.len() * 3 * 8).map(|k| k as f32 / 120.0).collect();
        for round in 0..8 {
            if round == 1 {
                // Six agents on four threads: a group each, whose updates move from
                // thread to thread as the threads come free.
                team = Team::from_learners(team.into_agents().unwrap(), 4).unwrap();
                let sizes: Vec<usize> = team.groups().iter().map(Sac::agents).collect();
                assert_eq!((sizes.as_slice(), team.threads()), ([1; 6].as_slice(), 4));
            }
            if round == 5 {
                team = Team::from_learners(team.into_agents().unwrap(), 2).unwrap();
                let sizes: Vec<usize> = team.groups().iter().map(Sac::agents).collect();
                assert_eq!(sizes, [3, 3]);
            }
            let parts = |r: &mut Vec<ReplayBuffer>| -> Vec<Minibatch> {
                r.iter_mut().map(|r| r.sample(64, Device::Cpu).unwrap()).collect()
            };
            // One update a call in the first round, three from then on, each at its
            // own learning rate.
            let per_call = if round == 0 { 1 } else { 3 };
            let scales: Vec<f64> = (0..per_call).map(|j| 1.0 - (round * 3 + j) as f64 / 40.0).collect();
            let mut a = Vec::new();
            for &scale in &scales {
                batch.set_learning_rate_scale(scale);
                a.push(batch.update(&Minibatch::concat(&parts(&mut for_batch))));
            }
            let team_parts: Vec<Vec<Minibatch>> = (0..per_call).map(|_| parts(&mut for_team)).collect();
            let b = team.update_many(&team_parts, Some(&scales));
            assert_eq!(a, b, "round {round}: the statistics differ");
            assert_eq!(batch.act(&obs, false).unwrap(), team.act(&obs, false).unwrap(), "round {round}: actions");
            assert_eq!(team.updates(), batch.updates());
        }
        assert!(agents_of(vec![batch]) == agents_of(team.into_agents().unwrap()), "the parameters differ");
    }
    let err = Team::new(config(flow()), &seeds, 0, 3, 2, Device::Cpu).unwrap_err().to_string();
    assert!(err.contains("threads"), "{err}");
}
