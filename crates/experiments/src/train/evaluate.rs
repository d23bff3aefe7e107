//! Frozen-policy evaluation: every agent of one or more learners acting in its own
//! experiment's evaluation environments (the same starts every time), measured
//! with the scenario's metrics.

use boxworld::{Batch, BoxWorldConfig, Dynamics};
use glam::Vec2;
use oracle::AnyOracle;
use sac_flow::{Sac, stream_seed};

use super::Experiment;
use crate::error::RunError;
use crate::metrics::{EpisodeMetrics, Metrics, Summary, summarize};

/// Runs `eval_episodes` episodes of each agent's frozen policy on `dynamics`,
/// agent `k` of `learners` (their agents in order) in experiment `k`'s
/// evaluation (the same starts every time), each learner acting in one call per
/// step. `stop` is asked before every step: when it says so, the evaluation is
/// given up and `None` returned (an evaluation depends on nothing but the
/// learner, so it can be run again from the start).
pub fn evaluate_all(
    experiments: &[&Experiment],
    learners: &mut [Sac],
    dynamics: Dynamics,
    policy: EvalPolicy,
    stop: &dyn Fn() -> bool,
) -> Result<Option<Vec<Evaluation>>, RunError> {
    let agents: usize = learners.iter().map(Sac::agents).sum();
    if experiments.len() != agents {
        return Err(RunError::Batch(format!("{} evaluations for learners of {agents} agents", experiments.len())));
    }
    // The plane's metrics, before any step (an error in a world of another dimension).
    let metrics: Vec<&Metrics<AnyOracle>> = experiments.iter().map(|e| e.metrics()).collect::<Result<_, _>>()?;
    let mut runs: Vec<EvalRun> = experiments.iter().map(|e| EvalRun::new(e, dynamics)).collect::<Result<_, _>>()?;
    let horizon = experiments.iter().map(|e| e.config().env.horizon).max().unwrap_or(0);
    let mut obs: Vec<f32> = Vec::new();
    for _ in 0..horizon {
        if stop() {
            return Ok(None);
        }
        obs.clear();
        runs.iter().for_each(|r| obs.extend_from_slice(&r.obs));
        let actions =
            sac_flow::guarded("acting", || Sac::act_each(learners, &obs, policy == EvalPolicy::Deterministic))?;
        let mut at = 0;
        for r in &mut runs {
            let len = r.obs.len() / r.batch.obs_dim() * r.batch.dim();
            r.step(&actions[at..at + len])?;
            at += len;
        }
    }
    Ok(Some(runs.into_iter().zip(metrics).map(|(r, m)| r.finish(m)).collect()))
}

/// One experiment's evaluation in progress.
struct EvalRun {
    batch: Batch,
    obs: Vec<f32>,
    states: Vec<Vec<Vec2>>,
    steps: Vec<Vec<Stepped>>,
    ended: Vec<Option<bool>>,
}

impl EvalRun {
    /// `experiment`'s evaluation environments, reset, with nothing recorded yet.
    fn new(experiment: &Experiment, dynamics: Dynamics) -> Result<Self, RunError> {
        let run = experiment.config();
        let n = run.train.eval_episodes;
        let env = BoxWorldConfig { dynamics, ..run.env.clone() };
        let mut batch = Batch::new(
            env,
            experiment.oracle().clone(),
            experiment.shaping().clone(),
            n,
            stream_seed(run.train.seed, "eval", 0),
        )?;
        batch.set_drift(experiment.drift(dynamics))?;
        let states: Vec<Vec<Vec2>> = batch.positions().chunks(2).map(|p| vec![Vec2::new(p[0], p[1])]).collect();
        let obs = batch.obs().to_vec();
        Ok(Self { batch, obs, states, steps: vec![Vec::new(); n], ended: vec![None; n] })
    }

    fn step(&mut self, actions: &[f32]) -> Result<(), RunError> {
        let batch = &mut self.batch;
        batch.step(actions)?;
        for (k, fin) in batch.final_obs().chunks(batch.obs_dim()).enumerate() {
            if self.ended[k].is_none() {
                self.states[k].push(Vec2::new(fin[0], fin[1]));
                let (terminated, truncated) = (batch.terminated()[k], batch.truncated()[k]);
                self.steps[k].push(Stepped {
                    base: batch.base_rewards()[k],
                    shaping: batch.shaping_rewards()[k],
                    terminated,
                    truncated,
                });
                if terminated || truncated {
                    self.ended[k] = Some(terminated);
                }
            }
        }
        self.obs.copy_from_slice(batch.obs());
        Ok(())
    }

    fn finish(self, metrics: &Metrics<AnyOracle>) -> Evaluation {
        let episodes: Vec<EpisodeMetrics> =
            self.states.iter().zip(&self.ended).map(|(s, e)| metrics.episode(s, e.unwrap_or(false))).collect();
        Evaluation { summary: summarize(&episodes), episodes, states: self.states, steps: self.steps }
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
