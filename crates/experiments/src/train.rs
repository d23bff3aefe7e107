//! The training driver: a vectorised box-world batch feeding a SAC learner, with
//! random warm-up, several gradient updates per batch step and periodic
//! frozen-policy evaluation (`docs/design.md`, "The metrics").

use boxworld::{Batch, BoxWorldConfig, Dynamics};
use glam::Vec2;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use sac_flow::{ReplayBuffer, Sac, UpdateStats};
use serde::Serialize;
use shaping::Shaping;

use crate::metrics::{EpisodeMetrics, Metrics, Summary, summarize};

/// A point of the training curve.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct EvalPoint {
    /// Gradient updates so far.
    pub updates: u64,
    /// Environment transitions so far.
    pub env_steps: usize,
    /// The frozen policy's metrics on the simulator.
    pub summary: Summary,
}

pub use crate::config::{LrSchedule, RecordConfig, RunConfig, TrainConfig};
pub use crate::error::RunError;

/// The result of a training run.
pub struct Trained {
    /// The learner at the end (or when the run was stopped).
    pub sac: Sac,
    /// Evaluations during training.
    pub curve: Vec<EvalPoint>,
    /// Environment transitions taken.
    pub env_steps: usize,
    /// Whether [`Observer::stop`] ended the run early.
    pub stopped: bool,
}

/// What a caller sees of a training run while it happens. Every method has a
/// default that does nothing.
pub trait Observer {
    /// After every batch step: transitions and updates so far.
    fn step(&mut self, _env_steps: usize, _updates: u64) {}
    /// Every `record.log_every_updates` updates: the mean statistics since the last call.
    fn stats(&mut self, _updates: u64, _stats: &UpdateStats) -> Result<(), RunError> {
        Ok(())
    }
    /// After every periodic evaluation (a good moment for a checkpoint), with
    /// each evaluation episode's visited states.
    fn eval(&mut self, _sac: &Sac, _point: &EvalPoint, _states: &[Vec<Vec2>]) -> Result<(), RunError> {
        Ok(())
    }
    /// Checked after every batch step: `true` ends the run early (for `Ctrl-C`).
    fn stop(&self) -> bool {
        false
    }
}

/// An [`Observer`] that only sees the evaluations.
impl<F: FnMut(&EvalPoint)> Observer for F {
    fn eval(&mut self, _sac: &Sac, point: &EvalPoint, _states: &[Vec<Vec2>]) -> Result<(), RunError> {
        self(point);
        Ok(())
    }
}

/// Running sums of [`UpdateStats`].
#[derive(Default)]
struct StatsMean {
    sum: [f64; 6],
    n: u32,
}

impl StatsMean {
    fn add(&mut self, s: &UpdateStats) {
        for (acc, x) in
            self.sum.iter_mut().zip([s.critic_loss, s.actor_loss, s.alpha_loss, s.alpha, s.entropy, s.q_mean])
        {
            *acc += x;
        }
        self.n += 1;
    }

    fn take(&mut self) -> UpdateStats {
        let n = f64::from(self.n.max(1));
        let [critic_loss, actor_loss, alpha_loss, alpha, entropy, q_mean] = self.sum.map(|x| x / n);
        *self = Self::default();
        UpdateStats { critic_loss, actor_loss, alpha_loss, alpha, entropy, q_mean }
    }
}

/// Fails when an update's statistics are not finite numbers: a diverging learner
/// stops with its cause instead of training on for hours.
fn check_finite(updates: u64, s: &UpdateStats) -> Result<(), RunError> {
    for (quantity, value) in [
        ("critic loss", s.critic_loss),
        ("actor loss", s.actor_loss),
        ("temperature loss", s.alpha_loss),
        ("temperature α", s.alpha),
        ("mean Q", s.q_mean),
    ] {
        if !value.is_finite() {
            return Err(RunError::Diverged { updates, quantity, value });
        }
    }
    Ok(())
}

/// Trains one run, reporting to `observer` as it goes. The configuration is
/// resolved and checked first ([`RunConfig::resolved`]).
pub fn train(run: &RunConfig, device: tch::Device, observer: &mut impl Observer) -> Result<Trained, RunError> {
    let run = &run.clone().resolved()?;
    let t = &run.train;
    let oracle = run.oracle.build()?;
    let shaping = run.shaping.build(2)?;
    let learner = run.learner.clone();
    let mut batch = Batch::new(run.env.clone(), oracle.clone(), shaping, t.n_envs, t.seed)?;
    let od = batch.obs_dim();
    let mut sac = Sac::new(learner.clone(), od, 2, device)?;
    let mut replay = ReplayBuffer::new(learner.replay_capacity, od, 2, learner.seed ^ 0x5EED)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(t.seed ^ 0xA11CE);
    let lim = run.env.action_limit;
    let mut curve = Vec::new();
    let mut obs = batch.obs().to_vec();
    let steps = t.env_steps.div_ceil(t.n_envs);
    // Updates in the whole run: every batch step from the first one that starts
    // at or after the warm-up does `updates_per_step`.
    let total_updates = (steps.saturating_sub(t.warmup_steps.div_ceil(t.n_envs)) * t.updates_per_step) as u64;
    let mut next_eval = t.eval_every_updates as u64;
    let mut stats = StatsMean::default();
    let mut env_steps = 0;
    for step in 0..steps {
        if observer.stop() {
            return Ok(Trained { sac, curve, env_steps, stopped: true });
        }
        let actions: Vec<f32> = if env_steps < t.warmup_steps {
            (0..2 * t.n_envs).map(|_| rng.random_range(-lim..=lim)).collect()
        } else {
            sac.act(&obs, false)?
        };
        batch.step(&actions)?;
        replay.push_batch(&obs, &actions, batch.rewards(), batch.final_obs(), batch.terminated(), batch.truncated())?;
        obs.copy_from_slice(batch.obs());
        let learning = env_steps >= t.warmup_steps;
        env_steps = (step + 1) * t.n_envs;
        if learning {
            for _ in 0..t.updates_per_step {
                if t.lr_schedule == LrSchedule::Linear {
                    sac.set_learning_rate_scale(1.0 - sac.updates() as f64 / total_updates.max(1) as f64);
                }
                let b = replay.sample(learner.batch_size, device)?;
                let s = sac.update(&b);
                check_finite(sac.updates(), &s)?;
                stats.add(&s);
                let every = run.record.log_every_updates as u64;
                if every > 0 && sac.updates() % every == 0 {
                    observer.stats(sac.updates(), &stats.take())?;
                }
            }
        }
        observer.step(env_steps, sac.updates());
        if t.eval_every_updates > 0 && sac.updates() >= next_eval {
            next_eval += t.eval_every_updates as u64;
            let evaluation = evaluate(run, &sac, Dynamics::Simulator, EvalPolicy::Deterministic)?;
            let point = EvalPoint { updates: sac.updates(), env_steps, summary: evaluation.summary };
            observer.eval(&sac, &point, &evaluation.states)?;
            curve.push(point);
        }
    }
    Ok(Trained { sac, curve, env_steps, stopped: false })
}

/// What an evaluation measured.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The summary over all episodes.
    pub summary: Summary,
    /// Each episode's metrics.
    pub episodes: Vec<EpisodeMetrics>,
    /// Each episode's visited states `s_0, …, s_T`.
    pub states: Vec<Vec<Vec2>>,
}

/// How the frozen policy picks its actions in an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EvalPolicy {
    /// The deterministic action (the tanh-Gaussian's mean, the flow's image of `z = 0`).
    Deterministic,
    /// A sample of the policy, as a deployed SAC agent is often run. It draws from
    /// libtorch's generator, so it belongs after training, where it cannot change
    /// the training run.
    Stochastic,
}

impl EvalPolicy {
    /// Its name in files: `deterministic` or `stochastic`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Deterministic => "deterministic",
            Self::Stochastic => "stochastic",
        }
    }
}

/// Runs `eval_episodes` episodes of the frozen policy on `dynamics`.
pub fn evaluate(run: &RunConfig, sac: &Sac, dynamics: Dynamics, policy: EvalPolicy) -> Result<Evaluation, RunError> {
    let oracle = run.oracle.build()?;
    let w = run.rotation()?;
    let metrics = Metrics::new(&oracle, run.u_mid(), &w, run.metrics)?;
    let n = run.train.eval_episodes;
    let env = BoxWorldConfig { dynamics, ..run.env.clone() };
    let mut batch = Batch::new(env, oracle.clone(), Shaping::None, n, run.train.seed ^ 0xE7A1)?;
    let mut states: Vec<Vec<Vec2>> = batch.positions().chunks(2).map(|p| vec![Vec2::new(p[0], p[1])]).collect();
    let mut ended: Vec<Option<bool>> = vec![None; n];
    let mut obs = batch.obs().to_vec();
    for _ in 0..run.env.horizon {
        let actions = sac.act(&obs, policy == EvalPolicy::Deterministic)?;
        batch.step(&actions)?;
        for (k, fin) in batch.final_obs().chunks(batch.obs_dim()).enumerate() {
            if ended[k].is_none() {
                states[k].push(Vec2::new(fin[0], fin[1]));
                if batch.terminated()[k] || batch.truncated()[k] {
                    ended[k] = Some(batch.terminated()[k]);
                }
            }
        }
        obs.copy_from_slice(batch.obs());
    }
    let episodes: Vec<EpisodeMetrics> =
        states.iter().zip(&ended).map(|(s, e)| metrics.episode(s, e.unwrap_or(false))).collect();
    Ok(Evaluation { summary: summarize(&episodes), episodes, states })
}
