//! Tests of the learner: the flow's identity at init, invertibility and exact
//! log-likelihood (numerical Jacobian), the tanh-Gaussian closed form, the critic
//! target, Polyak averaging, learning a one-step task with both actors,
//! checkpoints, determinism and bad input.

use std::sync::Mutex;

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use sac_flow::*;
use tch::nn::{self, VarStore};
use tch::{Device, Kind, Tensor};

/// libtorch's generator is global: tests that draw from it take turns.
static TORCH_RNG: Mutex<()> = Mutex::new(());

fn lock() -> std::sync::MutexGuard<'static, ()> {
    TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner())
}

fn flow(vs: &VarStore, blocks: usize, init: LinearInit) -> FlowActor {
    flow_in(vs, blocks, init, EntropyUnits::Normalized)
}

fn flow_in(vs: &VarStore, blocks: usize, init: LinearInit, units: EntropyUnits) -> FlowActor {
    FlowActor::new(
        &Builder::new(vs),
        3,
        2,
        &FlowConfig { blocks, hidden: 32, embed: 8, linear_init: init },
        Squash::new(0.1, units),
        1.0,
    )
}

/// Moves every trainable parameter away from its initial value, so the couplings
/// are not the identity.
fn perturb(vs: &VarStore, scale: f64) {
    tch::no_grad(|| {
        for mut v in vs.trainable_variables() {
            let noise = v.randn_like() * scale;
            let _ = v.g_add_(&noise);
        }
    });
}

#[test]
fn the_flow_starts_as_the_identity_before_the_squash() {
    let _g = lock();
    tch::manual_seed(1);
    let vs = VarStore::new(Device::Cpu);
    let f = flow(&vs, 4, LinearInit::Identity);
    let obs = Tensor::randn([1, 64, 3], (Kind::Float, Device::Cpu));
    let z = Tensor::randn([1, 64, 2], (Kind::Float, Device::Cpu));
    let (x, logdet) = f.transform(&obs, &z);
    assert!((x - &z).abs().max().double_value(&[]) < 1e-6);
    assert!(logdet.abs().max().double_value(&[]) < 1e-6);
    // So the deterministic action is a_max·tanh(0) = 0.
    assert!(f.deterministic(&obs).abs().max().double_value(&[]) < 1e-7);
}

#[test]
fn the_flow_is_invertible() {
    let _g = lock();
    tch::manual_seed(2);
    let mut vs = VarStore::new(Device::Cpu);
    let f = flow(&vs, 6, LinearInit::RandomOrthogonal);
    perturb(&vs, 0.05);
    vs.double();
    let opts = (Kind::Double, Device::Cpu);
    let obs = Tensor::randn([1, 128, 3], opts);
    let z = Tensor::randn([1, 128, 2], opts) * 0.5;
    let (a, _) = f.action_and_log_prob(&obs, &z);
    let back = f.inverse(&obs, &a);
    let err = (back - &z).abs().max().double_value(&[]);
    assert!(err < 1e-6, "z → a → z error {err}");
}

/// Central-difference Jacobian of `f: ℝ² → ℝ²` at `z` (`[1, 1, 2]`: one agent,
/// one row; f64).
fn jacobian(f: impl Fn(&Tensor) -> Tensor, z: &Tensor) -> [[f64; 2]; 2] {
    let h = 1e-6;
    let mut jac = [[0.0_f64; 2]; 2];
    for j in 0..2_usize {
        let mut step = [0.0_f64; 2];
        step[j] = h;
        let dz = Tensor::from_slice(&step).view([1, 1, 2]);
        let col = (f(&(z + &dz)) - f(&(z - &dz))) / (2.0 * h);
        for (i, row) in jac.iter_mut().enumerate() {
            row[j] = col.double_value(&[0, 0, i as i64]);
        }
    }
    jac
}

fn log_abs_det(j: [[f64; 2]; 2]) -> f64 {
    (j[0][0] * j[1][1] - j[0][1] * j[1][0]).abs().ln()
}

/// `log π(a|s) = log N(z) − log|det ∂ã/∂z|` with the Jacobian from central
/// differences, in f64, for random states, noise and (perturbed) parameters: first
/// for the flow before the squash, then for the whole map, in both units: `ã` is
/// the normalised action `a/a_max` or the scaled action `a` itself.
#[test]
fn flow_log_likelihood_matches_a_numerical_jacobian() {
    let _g = lock();
    for (units, unit_of_a) in [(EntropyUnits::Normalized, 0.1), (EntropyUnits::Scaled, 1.0)] {
        tch::manual_seed(3);
        let mut vs = VarStore::new(Device::Cpu);
        let f = flow_in(&vs, 5, LinearInit::RandomOrthogonal, units);
        perturb(&vs, 0.05);
        vs.double();
        let opts = (Kind::Double, Device::Cpu);
        let mut checked_full = 0;
        for trial in 0..30 {
            let obs = Tensor::randn([1, 1, 3], opts);
            let z = Tensor::randn([1, 1, 2], opts) * 0.7;
            // The flow's own log-determinant.
            let (x, logdet) = f.transform(&obs, &z);
            let numeric = log_abs_det(jacobian(|z| f.transform(&obs, z).0, &z));
            assert!(
                (logdet.double_value(&[0, 0]) - numeric).abs() < 1e-5,
                "trial {trial}: flow log-det {} vs {numeric}",
                logdet.double_value(&[0, 0])
            );
            // The whole policy, where tanh is not saturated (the squash term
            // carries a +1e-6 regulariser that only matters near |tanh x| = 1).
            if x.tanh().abs().max().double_value(&[]) > 0.95 {
                continue;
            }
            checked_full += 1;
            let (_, logp) = f.action_and_log_prob(&obs, &z);
            let zz: Vec<f64> = Vec::try_from(z.flatten(0, -1)).unwrap();
            let log_n = -0.5 * (zz[0] * zz[0] + zz[1] * zz[1]) - (2.0 * std::f64::consts::PI).ln();
            let expected = log_n - log_abs_det(jacobian(|z| f.action_and_log_prob(&obs, z).0 / unit_of_a, &z));
            let got = logp.double_value(&[0, 0]);
            assert!((got - expected).abs() < 1e-3, "{units:?}, trial {trial}: log π {got} vs numerical {expected}");
        }
        assert!(checked_full >= 10, "only {checked_full} unsaturated trials");
    }
}

/// The closed form of the tanh-Gaussian's `log π`, over the normalised action
/// `tanh u` (`−Σ log(1 − tanh²u)`) or the scaled action `0.1·tanh u` (a further
/// `−2·log 0.1`).
#[test]
fn tanh_gaussian_log_probability_matches_the_closed_form() {
    let _g = lock();
    for units in [EntropyUnits::Normalized, EntropyUnits::Scaled] {
        tch::manual_seed(4);
        let vs = VarStore::new(Device::Cpu);
        let g = GaussianActor::new(&Builder::new(&vs), 3, 2, 32, Squash::new(0.1, units));
        let obs = Tensor::randn([1, 16, 3], (Kind::Float, Device::Cpu));
        let u = Tensor::randn([1, 16, 2], (Kind::Float, Device::Cpu));
        let (a, logp) = g.action_and_log_prob(&obs, &u);
        let (mean, log_std) = g.distribution(&obs);
        for k in 0..16 {
            let mut expected = 0.0;
            for i in 0..2 {
                let at = [0, k, i];
                let (uu, m, ls) = (u.double_value(&at), mean.double_value(&at), log_std.double_value(&at));
                let sd = ls.exp();
                expected += -(uu - m).powi(2) / (2.0 * sd * sd) - sd.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
                expected -= (1.0 - uu.tanh().powi(2) + 1e-6).ln();
                if units == EntropyUnits::Scaled {
                    expected -= 0.1_f64.ln();
                }
                assert!((a.double_value(&at) - 0.1 * uu.tanh()).abs() < 1e-7);
                assert!((-5.0..=2.0).contains(&ls));
            }
            assert!(
                (logp.double_value(&[0, k]) - expected).abs() < 1e-3,
                "{units:?}: {} vs {expected}",
                logp.double_value(&[0, k])
            );
        }
    }
}

/// `log π_scaled = log π_normalized − d·log a_max` for both actors, the same
/// parameters and the same noise; the actions themselves do not depend on the units.
#[test]
fn the_two_entropy_units_differ_by_d_log_a_max() {
    let _g = lock();
    let a_max = 0.25;
    let opts = (Kind::Double, Device::Cpu);
    let obs = Tensor::randn([1, 32, 3], opts);
    let noise = Tensor::randn([1, 32, 2], opts);
    let mut per_units = Vec::new();
    for units in [EntropyUnits::Normalized, EntropyUnits::Scaled] {
        let squash = Squash::new(a_max, units);
        tch::manual_seed(5);
        let mut gvs = VarStore::new(Device::Cpu);
        let g = GaussianActor::new(&Builder::new(&gvs), 3, 2, 32, squash);
        gvs.double();
        tch::manual_seed(6);
        let mut fvs = VarStore::new(Device::Cpu);
        let f = FlowActor::new(
            &Builder::new(&fvs),
            3,
            2,
            &FlowConfig { blocks: 3, hidden: 32, embed: 8, linear_init: LinearInit::RandomOrthogonal },
            squash,
            1.0,
        );
        perturb(&fvs, 0.05);
        fvs.double();
        per_units.push([g.action_and_log_prob(&obs, &noise), f.action_and_log_prob(&obs, &noise)]);
    }
    let shift = -2.0 * a_max.ln();
    assert!((shift - Squash::new(a_max, EntropyUnits::Scaled).log_prob_offset(2)).abs() < 1e-12);
    assert_eq!(Squash::new(a_max, EntropyUnits::Normalized).log_prob_offset(2), 0.0);
    for (actor, ((a_n, lp_n), (a_s, lp_s))) in ["gaussian", "flow"].iter().zip(per_units[0].iter().zip(&per_units[1])) {
        assert!(a_n.abs().max().double_value(&[]) > 0.0, "{actor}: actions");
        assert!((a_n - a_s).abs().max().double_value(&[]) == 0.0, "{actor}: the actions differ between units");
        let err = (lp_s - (lp_n + shift)).abs().max().double_value(&[]);
        assert!(err < 1e-9, "{actor}: log π_scaled − (log π_normalized − d·log a_max) = {err}");
    }
}

fn small(actor: ActorConfig) -> SacConfig {
    SacConfig {
        actor,
        critic_hidden: 64,
        actor_lr: 3e-4,
        critic_lr: 1e-3,
        alpha_lr: 1e-3,
        tau: 0.005,
        batch_size: 256,
        replay_capacity: 100_000,
        ..SacConfig::paper()
    }
}

fn small_flow() -> ActorConfig {
    ActorConfig::Flow(FlowConfig { blocks: 2, hidden: 64, embed: 16, linear_init: LinearInit::Identity })
}

fn minibatch(terminated: [f32; 3], truncated: [f32; 3]) -> Minibatch {
    let opts = (Kind::Float, Device::Cpu);
    Minibatch {
        obs: Tensor::from_slice(&[0.1_f32, 0.2, 0.3, 0.4, 0.5, 0.6]).view([1, 3, 2]),
        actions: Tensor::from_slice(&[0.05_f32, -0.05, 0.0, 0.1, -0.1, 0.02]).view([1, 3, 2]),
        rewards: Tensor::from_slice(&[1.0_f32, 2.0, 3.0]).view([1, 3]),
        next_obs: Tensor::from_slice(&[0.2_f32, 0.2, 0.3, 0.5, 0.5, 0.7]).view([1, 3, 2]),
        terminated: Tensor::from_slice(&terminated).to_kind(opts.0).view([1, 3]),
        truncated: Tensor::from_slice(&truncated).to_kind(opts.0).view([1, 3]),
    }
}

/// `y = r + γ(1 − done)(min_i Q̄_i(s', a') − α log π(a'|s'))`, recomputed by hand
/// with the same noise.
fn expected_target(sac: &Sac, b: &Minibatch, done: [f32; 3]) -> Vec<f32> {
    let (next_a, next_logp) = tch::no_grad(|| sac.policy().sample(&b.next_obs, &noise()));
    let q: Vec<f32> =
        Vec::try_from(tch::no_grad(|| sac.target_critic().min(&b.next_obs, &next_a)).flatten(0, -1)).unwrap();
    let lp: Vec<f32> = Vec::try_from(next_logp.flatten(0, -1)).unwrap();
    let r: Vec<f32> = Vec::try_from(b.rewards.flatten(0, -1)).unwrap();
    let (gamma, alpha) = (sac.config().gamma as f32, sac.alpha(0) as f32);
    (0..3).map(|k| r[k] + gamma * (1.0 - done[k]) * (q[k] - alpha * lp[k])).collect()
}

/// Fixed noise for the three next actions of [`minibatch`].
fn noise() -> Tensor {
    Tensor::from_slice(&[0.3_f32, -1.2, 0.7, 0.1, -0.4, 2.0]).view([1, 3, 2])
}

fn target_of(sac: &Sac, b: &Minibatch) -> Vec<f32> {
    Vec::try_from(sac.critic_target(b, &noise()).flatten(0, -1)).unwrap()
}

#[test]
fn critic_target_on_a_hand_made_batch() {
    let _g = lock();
    // Transition 0 terminated, 1 truncated (the horizon), 2 neither.
    let b = minibatch([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    let sac = Sac::new(small(ActorConfig::Gaussian { hidden: 32 }), 2, 2, Device::Cpu).unwrap();
    let y = target_of(&sac, &b);
    let e = expected_target(&sac, &b, [1.0, 0.0, 0.0]);
    for k in 0..3 {
        assert!((y[k] - e[k]).abs() < 1e-5, "{y:?} vs {e:?}");
    }
    assert_eq!(y[0], 1.0, "a terminated transition does not bootstrap");
    assert!((y[1] - 2.0).abs() > 1e-4, "a truncated one does (bootstrap_at_horizon = true)");

    // Without bootstrapping at the horizon, the truncated transition stops too.
    let mut cfg = small(ActorConfig::Gaussian { hidden: 32 });
    cfg.bootstrap_at_horizon = false;
    let sac = Sac::new(cfg, 2, 2, Device::Cpu).unwrap();
    let y = target_of(&sac, &b);
    let e = expected_target(&sac, &b, [1.0, 1.0, 0.0]);
    assert_eq!((y[0], y[1]), (1.0, 2.0));
    assert!((y[2] - e[2]).abs() < 1e-5);
}

#[test]
fn both_temperature_losses_see_the_same_entropy_and_differ_by_their_factor() {
    let _g = lock();
    let b = minibatch([0.0; 3], [0.0; 3]);
    let mut losses = Vec::new();
    for form in [TemperatureLoss::LogAlpha, TemperatureLoss::Alpha] {
        tch::manual_seed(5);
        let mut cfg = small(ActorConfig::Gaussian { hidden: 32 });
        cfg.temperature_loss = form;
        let mut sac = Sac::new(cfg, 2, 2, Device::Cpu).unwrap();
        let alpha0 = sac.alpha(0);
        let stats = sac.update(&b)[0];
        // E[log π + H̄] = −entropy + H̄; the loss is −log α₀ or −α₀ times it.
        let gap = -stats.entropy + sac.config().target_entropy;
        let factor = match form {
            TemperatureLoss::LogAlpha => -alpha0.ln(),
            TemperatureLoss::Alpha => -alpha0,
        };
        assert!(
            (stats.alpha_loss - factor * gap).abs() < 1e-4 * gap.abs().max(1.0),
            "{form:?}: {} vs {}",
            stats.alpha_loss,
            factor * gap
        );
        // Both step log α the same way: up when the entropy is below the target.
        assert_eq!(sac.alpha(0) > alpha0, stats.entropy < sac.config().target_entropy, "{form:?}");
        losses.push(stats.alpha_loss);
    }
    let ratio = losses[1] / losses[0];
    assert!((ratio - 0.1 / 0.1_f64.ln()).abs() < 1e-3, "same samples, factors α₀ / log α₀: {ratio}");
    let parsed: SacConfig = serde_json::from_str(r#"{"temperature_loss": "alpha"}"#).unwrap();
    assert_eq!(parsed.temperature_loss, TemperatureLoss::Alpha);
    assert!(serde_json::from_str::<SacConfig>(r#"{"temperature_loss": "alfa"}"#).is_err());
}

#[test]
fn polyak_averaging_on_known_tensors() {
    let target = VarStore::new(Device::Cpu);
    let online = VarStore::new(Device::Cpu);
    let t = target.root().var("w", &[1, 3], nn::Init::Const(0.0));
    let _o = online.root().var("w", &[1, 3], nn::Init::Const(1.0));
    polyak(&target, &online, 0.25);
    assert_eq!(Vec::<f32>::try_from(t.flatten(0, -1)).unwrap(), vec![0.25; 3]);
    polyak(&target, &online, 0.25);
    assert_eq!(Vec::<f32>::try_from(t.flatten(0, -1)).unwrap(), vec![0.4375; 3]);
}

/// A one-step task with a known optimum: `r = −100·‖a − a*(s)‖²`,
/// `a*(s) = 0.08·(s₀, −s₁)`, every transition terminal.
fn one_step_task(actor: ActorConfig, updates: usize) -> f64 {
    let mut cfg = small(actor);
    cfg.seed = 11;
    cfg.initial_alpha = 0.01;
    let mut sac = Sac::new(cfg, 2, 2, Device::Cpu).unwrap();
    let mut replay = ReplayBuffer::new(100_000, 2, 2, 5).unwrap();
    let n = 20_000;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(17);
    let obs: Vec<f32> = (0..2 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let actions: Vec<f32> = (0..2 * n).map(|_| rng.random_range(-0.1..0.1)).collect();
    let best = |s: &[f32]| [0.08 * s[0], -0.08 * s[1]];
    let rewards: Vec<f32> = obs
        .chunks(2)
        .zip(actions.chunks(2))
        .map(|(s, a)| {
            let t = best(s);
            -100.0 * ((a[0] - t[0]).powi(2) + (a[1] - t[1]).powi(2))
        })
        .collect();
    replay.push_batch(&obs, &actions, &rewards, &obs, &vec![true; n], &vec![false; n]).unwrap();
    for i in 0..updates {
        let b = replay.sample(256, Device::Cpu).unwrap();
        let st = sac.update(&b);
        if std::env::var("DEBUG_SAC").is_ok() && i % 100 == 0 {
            eprintln!("{i}: {st:?}");
        }
    }
    let test: Vec<f32> = (0..200).map(|_| rng.random_range(-0.9..0.9)).collect();
    let acts = sac.act(&test, true).unwrap();
    let err: f64 = test
        .chunks(2)
        .zip(acts.chunks(2))
        .map(|(s, a)| {
            let t = best(s);
            f64::from(((a[0] - t[0]).powi(2) + (a[1] - t[1]).powi(2)).sqrt())
        })
        .sum::<f64>()
        / 100.0;
    err
}

#[test]
fn sac_learns_a_one_step_task_with_the_gaussian_actor() {
    let _g = lock();
    let err = one_step_task(ActorConfig::Gaussian { hidden: 64 }, 1500);
    // Actions span [−0.1, 0.1]²; a random policy is off by ≈ 0.08.
    assert!(err < 0.01, "mean distance to the optimum {err}");
}

#[test]
fn sac_learns_a_one_step_task_with_the_flow_actor() {
    let _g = lock();
    let err = one_step_task(small_flow(), 1500);
    assert!(err < 0.01, "mean distance to the optimum {err}");
}

/// The memory estimate counts exactly the parameters the learner builds.
#[test]
fn the_memory_estimate_counts_the_parameters_the_learner_builds() {
    let _guard = lock();
    for actor in [
        ActorConfig::Gaussian { hidden: 48 },
        ActorConfig::Flow(FlowConfig { blocks: 3, hidden: 40, embed: 24, ..FlowConfig::default() }),
    ] {
        let config = SacConfig { actor, critic_hidden: 56, ..SacConfig::default() };
        let sac = Sac::new(config.clone(), 5, 2, Device::Cpu).unwrap();
        let (actor, critic) = sac.parameter_counts();
        let (est_actor, est_critic) = config.parameter_counts(5, 2);
        assert_eq!((est_actor, est_critic), (actor as f64, critic as f64), "{config:?}");
        let m = config.memory(5, 2, 1000);
        assert!(m.networks >= 4.0 * 4.0 * (actor + critic) as f64 && m.replay > 0.0 && m.update > 0.0, "{m:?}");
    }
}
