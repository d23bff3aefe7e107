//! The training driver: a vectorised box-world batch feeding a SAC learner, with
//! random warm-up, several gradient updates per batch step and periodic
//! frozen-policy evaluation (`docs/design.md`, "The metrics").

use boxworld::{Batch, BatchState, BoxWorldConfig, Drift, Dynamics};
use glam::Vec2;
use oracle::AnyOracle;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use sac_flow::{ReplayBuffer, Sac, UpdateStats, stream_seed};
use serde::{Deserialize, Serialize};
use shaping::Shaping;

use crate::metrics::{EpisodeMetrics, Metrics, Summary, summarize};

/// A point of the training curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
    /// Whenever the run reaches a checkpoint (every `train.checkpoint_every_updates`
    /// updates, when stopped, and at the end): everything needed to continue it.
    fn checkpoint(&mut self, _snapshot: &Snapshot<'_>) -> Result<(), RunError> {
        Ok(())
    }
    /// Checked after every batch step: `true` ends the run early (for `Ctrl-C`).
    fn stop(&self) -> bool {
        false
    }
}

/// The driver's own state between two batch steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopState {
    /// The next batch step.
    pub step: usize,
    /// Environment transitions so far.
    pub env_steps: usize,
    /// The update count of the next periodic evaluation.
    pub next_eval: u64,
    /// The update count of the next periodic checkpoint.
    pub next_checkpoint: u64,
    /// The training statistics since they were last reported.
    pub stats: StatsMean,
    /// The training curve so far.
    pub curve: Vec<EvalPoint>,
    /// The stream of the warm-up's random actions.
    pub warmup: Xoshiro256PlusPlus,
}

/// A run at a checkpoint, borrowed: the learner (networks, optimisers,
/// temperature, counters), the replay buffer with its sampling stream, the
/// environments with theirs, and the driver's state.
pub struct Snapshot<'a> {
    /// The learner.
    pub sac: &'a Sac,
    /// The replay buffer.
    pub replay: &'a ReplayBuffer,
    /// The training environments.
    pub envs: BatchState,
    /// The driver.
    pub state: &'a LoopState,
}

/// A run at a checkpoint, owned: what [`train`] continues from.
pub struct Resume {
    /// The learner.
    pub sac: Sac,
    /// The replay buffer.
    pub replay: ReplayBuffer,
    /// The training environments.
    pub envs: BatchState,
    /// The driver.
    pub state: LoopState,
}

/// An [`Observer`] that only sees the evaluations.
impl<F: FnMut(&EvalPoint)> Observer for F {
    fn eval(&mut self, _sac: &Sac, point: &EvalPoint, _states: &[Vec<Vec2>]) -> Result<(), RunError> {
        self(point);
        Ok(())
    }
}

/// Running sums of [`UpdateStats`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StatsMean {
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

/// The gradient updates of a whole run: every batch step from the first one that
/// starts at or after the warm-up does `updates_per_step`.
pub fn total_updates(t: &TrainConfig) -> u64 {
    (t.env_steps.div_ceil(t.n_envs).saturating_sub(t.warmup_steps.div_ceil(t.n_envs)) * t.updates_per_step) as u64
}

/// Trains the run of `experiment`, reporting to `observer` as it goes, from the
/// start or from a checkpoint (`resume`, of this same configuration).
///
/// Every random stream is named and derived from `train.seed` and
/// `learner.seed` with [`stream_seed`]: `envs` (the training environments),
/// `replay` (minibatch sampling), `warmup` (the random actions before learning),
/// `eval` (the evaluation environments), and the learner's own (see [`Sac::new`]).
/// A run continued from a checkpoint therefore takes exactly the steps, and
/// writes exactly the numbers, of the uninterrupted run.
pub fn train(
    experiment: &Experiment,
    device: tch::Device,
    observer: &mut impl Observer,
    resume: Option<Resume>,
) -> Result<Trained, RunError> {
    let run = experiment.config();
    let t = &run.train;
    let learner = &run.learner;
    let (oracle, shaping) = (experiment.oracle().clone(), experiment.shaping().clone());
    let mut batch = Batch::new(run.env.clone(), oracle, shaping, t.n_envs, stream_seed(t.seed, "envs", 0))?;
    batch.set_drift(experiment.drift(Dynamics::Simulator));
    let od = batch.obs_dim();
    let (mut sac, mut replay, mut state) = match resume {
        Some(r) => {
            batch.restore(r.envs)?;
            (r.sac, r.replay, r.state)
        }
        None => (
            Sac::new(learner.clone(), od, 2, device)?,
            ReplayBuffer::new(learner.replay_capacity, od, 2, stream_seed(learner.seed, "replay", 0))?,
            LoopState {
                step: 0,
                env_steps: 0,
                next_eval: t.eval_every_updates as u64,
                next_checkpoint: t.checkpoint_every_updates as u64,
                stats: StatsMean::default(),
                curve: Vec::new(),
                warmup: Xoshiro256PlusPlus::seed_from_u64(stream_seed(t.seed, "warmup", 0)),
            },
        ),
    };
    let lim = run.env.action_limit;
    let mut obs = batch.obs().to_vec();
    let steps = t.env_steps.div_ceil(t.n_envs);
    let total_updates = total_updates(t);
    let every_checkpoint = t.checkpoint_every_updates as u64;
    loop {
        // A checkpoint on the cadence, when stopped and at the end, taken between
        // two batch steps.
        let (done, stopped) = (state.step >= steps, state.step < steps && observer.stop());
        let due = every_checkpoint > 0 && sac.updates() >= state.next_checkpoint;
        if due {
            state.next_checkpoint = (sac.updates() / every_checkpoint + 1) * every_checkpoint;
        }
        if due || done || stopped {
            observer.checkpoint(&Snapshot { sac: &sac, replay: &replay, envs: batch.state(), state: &state })?;
        }
        if done || stopped {
            return Ok(Trained { env_steps: state.env_steps, curve: state.curve, sac, stopped });
        }
        let actions: Vec<f32> = if state.env_steps < t.warmup_steps {
            (0..2 * t.n_envs).map(|_| state.warmup.random_range(-lim..=lim)).collect()
        } else {
            sac.act(&obs, false)?
        };
        batch.step(&actions)?;
        replay.push_batch(&obs, &actions, batch.rewards(), batch.final_obs(), batch.terminated(), batch.truncated())?;
        obs.copy_from_slice(batch.obs());
        let learning = state.env_steps >= t.warmup_steps;
        state.step += 1;
        state.env_steps = state.step * t.n_envs;
        if learning {
            for _ in 0..t.updates_per_step {
                if t.lr_schedule == LrSchedule::Linear {
                    sac.set_learning_rate_scale(1.0 - sac.updates() as f64 / total_updates.max(1) as f64);
                }
                let b = replay.sample(learner.batch_size, device)?;
                let s = sac.update(&b);
                check_finite(sac.updates(), &s)?;
                state.stats.add(&s);
                let every = run.record.log_every_updates as u64;
                if every > 0 && sac.updates() % every == 0 {
                    observer.stats(sac.updates(), &state.stats.take())?;
                }
            }
        }
        observer.step(state.env_steps, sac.updates());
        if t.eval_every_updates > 0 && sac.updates() >= state.next_eval {
            state.next_eval += t.eval_every_updates as u64;
            let evaluation = experiment.evaluate(&mut sac, Dynamics::Simulator, EvalPolicy::Deterministic)?;
            let point = EvalPoint { updates: sac.updates(), env_steps: state.env_steps, summary: evaluation.summary };
            observer.eval(&sac, &point, &evaluation.states)?;
            state.curve.push(point);
        }
    }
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
    /// Each episode's transitions as the environment stepped them: `steps[e][k]`
    /// is the transition from `states[e][k]` to `states[e][k + 1]`.
    pub steps: Vec<Vec<Stepped>>,
}

/// One evaluation transition's rewards and flags, as the environment reported them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepped {
    /// The task's reward.
    pub base: f32,
    /// The shaping reward of the run's design (not paid to the frozen policy,
    /// recorded for analysis).
    pub shaping: f32,
    /// The episode ended at the goal.
    pub terminated: bool,
    /// The episode ended at the horizon.
    pub truncated: bool,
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

/// A run's configuration, resolved, and built once into what training and
/// evaluation use: the oracle, the shaping reward and the metrics (with the
/// oracle's level set traced, once for every evaluation).
pub struct Experiment {
    config: RunConfig,
    shaping: Shaping,
    metrics: Metrics<AnyOracle>,
    world: World,
}

/// The drifts the two dynamics add to the nominal box world (none by default):
/// the simulator's learned correction, and the structured part of the "real"
/// world the learner never sees.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct World {
    /// Added to every simulator step (training, and evaluation on the simulator).
    pub simulator: Option<Drift>,
    /// Added to every real step (evaluation on the real dynamics).
    pub real: Option<Drift>,
}

impl Experiment {
    /// Resolves and checks `run` (as [`RunConfig::resolved`] does) and builds it.
    pub fn new(run: &RunConfig) -> Result<Self, RunError> {
        let config = run.clone().resolved_fields()?;
        let metrics = config.build_metrics(config.oracle.build()?)?;
        let shaping = config.shaping.build(2)?;
        Ok(Self { config, shaping, metrics, world: World::default() })
    }

    /// The run of `run` on another oracle than its config's (a learned `U`, for
    /// example), in `world`; `run.oracle` is not used.
    pub fn with_world(run: &RunConfig, oracle: AnyOracle, world: World) -> Result<Self, RunError> {
        let config = run.clone().resolved_fields()?;
        let metrics = config.build_metrics(oracle)?;
        let shaping = config.shaping.build(2)?;
        Ok(Self { config, shaping, metrics, world })
    }

    /// The drift the given dynamics add.
    pub fn drift(&self, dynamics: Dynamics) -> Option<Drift> {
        match dynamics {
            Dynamics::Simulator => self.world.simulator.clone(),
            Dynamics::Real => self.world.real.clone(),
        }
    }

    /// The resolved configuration: what the run saves as `config.json`.
    pub fn config(&self) -> &RunConfig {
        &self.config
    }

    /// The uncertainty oracle `U`.
    pub fn oracle(&self) -> &AnyOracle {
        self.metrics.oracle()
    }

    /// The shaping reward of the run's design.
    pub fn shaping(&self) -> &Shaping {
        &self.shaping
    }

    /// The metrics, with the level set traced.
    pub fn metrics(&self) -> &Metrics<AnyOracle> {
        &self.metrics
    }

    /// Runs `eval_episodes` episodes of the frozen policy on `dynamics`, from the
    /// evaluation's own random stream (the same starts every time).
    pub fn evaluate(&self, sac: &mut Sac, dynamics: Dynamics, policy: EvalPolicy) -> Result<Evaluation, RunError> {
        let (run, oracle, metrics) = (&self.config, self.oracle(), &self.metrics);
        let n = run.train.eval_episodes;
        let env = BoxWorldConfig { dynamics, ..run.env.clone() };
        let mut batch =
            Batch::new(env, oracle.clone(), self.shaping.clone(), n, stream_seed(run.train.seed, "eval", 0))?;
        batch.set_drift(self.drift(dynamics));
        let mut states: Vec<Vec<Vec2>> = batch.positions().chunks(2).map(|p| vec![Vec2::new(p[0], p[1])]).collect();
        let mut steps: Vec<Vec<Stepped>> = vec![Vec::new(); n];
        let mut ended: Vec<Option<bool>> = vec![None; n];
        let mut obs = batch.obs().to_vec();
        for _ in 0..run.env.horizon {
            let actions = sac.act(&obs, policy == EvalPolicy::Deterministic)?;
            batch.step(&actions)?;
            for (k, fin) in batch.final_obs().chunks(batch.obs_dim()).enumerate() {
                if ended[k].is_none() {
                    states[k].push(Vec2::new(fin[0], fin[1]));
                    let (terminated, truncated) = (batch.terminated()[k], batch.truncated()[k]);
                    steps[k].push(Stepped {
                        base: batch.base_rewards()[k],
                        shaping: batch.shaping_rewards()[k],
                        terminated,
                        truncated,
                    });
                    if terminated || truncated {
                        ended[k] = Some(terminated);
                    }
                }
            }
            obs.copy_from_slice(batch.obs());
        }
        let episodes: Vec<EpisodeMetrics> =
            states.iter().zip(&ended).map(|(s, e)| metrics.episode(s, e.unwrap_or(false))).collect();
        Ok(Evaluation { summary: summarize(&episodes), episodes, states, steps })
    }
}
