//! The training driver: a vectorised box-world batch feeding a SAC learner, with
//! random warm-up, several gradient updates per batch step and periodic
//! frozen-policy evaluation (SPEC §6–§7).

use boxworld::{Batch, BoxWorldConfig, Dynamics};
use glam::Vec2;
use oracle::OracleConfig;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use sac_flow::{ReplayBuffer, Sac, SacConfig};
use serde::{Deserialize, Serialize};
use shaping::{Shaping, ShapingConfig, SkewMatrix};

use crate::metrics::{EpisodeMetrics, Metrics, MetricsConfig, Summary, summarize};

/// The training schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Environments stepped together.
    pub n_envs: usize,
    /// Environment transitions in all (batch steps × `n_envs`).
    pub env_steps: usize,
    /// Transitions taken with uniform random actions before learning starts.
    pub warmup_steps: usize,
    /// Gradient updates after every batch step.
    pub updates_per_step: usize,
    /// Evaluate the frozen policy every this many updates (0: only at the end).
    pub eval_every_updates: usize,
    /// Evaluation episodes (run in parallel, deterministic policy).
    pub eval_episodes: usize,
    /// Seed of the environments and the warm-up actions.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self { n_envs: 16, env_steps: 45_000, warmup_steps: 5_000, updates_per_step: 8, eval_every_updates: 5_000, eval_episodes: 16, seed: 0 }
    }
}

/// One aggregate run configuration, saved next to the results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The uncertainty oracle.
    pub oracle: OracleConfig,
    /// The shaping reward.
    pub shaping: ShapingConfig,
    /// The environment.
    #[serde(default)]
    pub env: BoxWorldConfig,
    /// The learner.
    #[serde(default)]
    pub learner: SacConfig,
    /// The schedule.
    #[serde(default)]
    pub train: TrainConfig,
    /// Metric thresholds.
    #[serde(default)]
    pub metrics: MetricsConfig,
}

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

/// Anything that went wrong in a run, with its cause.
pub type RunError = Box<dyn std::error::Error + Send + Sync>;

/// The result of a training run.
pub struct Trained {
    /// The learner at the end.
    pub sac: Sac,
    /// Evaluations during training.
    pub curve: Vec<EvalPoint>,
}

fn target_level(run: &RunConfig) -> f32 {
    run.shaping.u_mid().unwrap_or(run.env.monitor.u_mid)
}

/// Trains one run; `on_eval` sees every evaluation as it happens (progress output).
pub fn train(run: &RunConfig, device: tch::Device, mut on_eval: impl FnMut(&EvalPoint)) -> Result<Trained, RunError> {
    let t = &run.train;
    let oracle = run.oracle.build()?;
    let shaping = run.shaping.build(2)?;
    let mut learner = run.learner.clone();
    learner.bootstrap_at_horizon = run.env.bootstraps_at_horizon();
    let mut batch = Batch::new(run.env.clone(), oracle.clone(), shaping, t.n_envs, t.seed)?;
    let od = batch.obs_dim();
    let mut sac = Sac::new(learner.clone(), od, 2, device)?;
    let mut replay = ReplayBuffer::new(learner.replay_capacity, od, 2, learner.seed ^ 0x5EED)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(t.seed ^ 0xA11CE);
    let lim = run.env.action_limit;
    let mut curve = Vec::new();
    let mut obs = batch.obs().to_vec();
    let steps = t.env_steps.div_ceil(t.n_envs);
    let mut next_eval = t.eval_every_updates as u64;
    for step in 0..steps {
        let done_steps = step * t.n_envs;
        let actions: Vec<f32> = if done_steps < t.warmup_steps {
            (0..2 * t.n_envs).map(|_| rng.random_range(-lim..=lim)).collect()
        } else {
            sac.act(&obs, false)?
        };
        batch.step(&actions)?;
        replay.push_batch(&obs, &actions, batch.rewards(), batch.final_obs(), batch.terminated(), batch.truncated())?;
        obs.copy_from_slice(batch.obs());
        if done_steps >= t.warmup_steps {
            for _ in 0..t.updates_per_step {
                let b = replay.sample(learner.batch_size, device)?;
                sac.update(&b);
            }
        }
        if t.eval_every_updates > 0 && sac.updates() >= next_eval {
            next_eval += t.eval_every_updates as u64;
            let point = EvalPoint { updates: sac.updates(), env_steps: done_steps + t.n_envs, summary: evaluate(run, &sac, Dynamics::Simulator)?.summary };
            on_eval(&point);
            curve.push(point);
        }
    }
    Ok(Trained { sac, curve })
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

/// Runs `eval_episodes` episodes of the frozen, deterministic policy on `dynamics`.
pub fn evaluate(run: &RunConfig, sac: &Sac, dynamics: Dynamics) -> Result<Evaluation, RunError> {
    let oracle = run.oracle.build()?;
    let w = match run.shaping.build(2)? {
        Shaping::VectorField(v) => v.w,
        _ => SkewMatrix::planar(),
    };
    let metrics = Metrics::new(&oracle, target_level(run), &w, run.metrics)?;
    let n = run.train.eval_episodes;
    let env = BoxWorldConfig { dynamics, ..run.env.clone() };
    let mut batch = Batch::new(env, oracle.clone(), Shaping::None, n, run.train.seed ^ 0xE7A1)?;
    let mut states: Vec<Vec<Vec2>> = batch.positions().chunks(2).map(|p| vec![Vec2::new(p[0], p[1])]).collect();
    let mut ended: Vec<Option<bool>> = vec![None; n];
    let mut obs = batch.obs().to_vec();
    for _ in 0..run.env.horizon {
        let actions = sac.act(&obs, true)?;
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
    let episodes: Vec<EpisodeMetrics> = states.iter().zip(&ended).map(|(s, e)| metrics.episode(s, e.unwrap_or(false))).collect();
    Ok(Evaluation { summary: summarize(&episodes), episodes, states })
}
