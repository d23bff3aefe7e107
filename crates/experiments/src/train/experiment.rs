//! A run's configuration built once into what training and evaluation use.

use boxworld::{Drift, Dynamics};
use oracle::AnyOracle;
use sac_flow::Sac;
use shaping::Shaping;

use super::bonus::Bonus;
use super::{EvalPolicy, Evaluation, evaluate_all};
use crate::config::{Built, RunConfig};
use crate::error::RunError;
use crate::metrics::Metrics;

/// A run's configuration, resolved, and built once into what training and
/// evaluation use: the oracle, the shaping reward and the metrics (with the
/// oracle's level set traced, once for every evaluation) and the exploration
/// bonus.
#[derive(Debug, Clone)]
pub struct Experiment {
    pub(super) config: RunConfig,
    shaping: Shaping,
    oracle: AnyOracle,
    metrics: Option<Metrics<AnyOracle>>,
    bonus: Bonus,
    pub(super) world: World,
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
    /// Resolves and checks `run` (as [`RunConfig::resolved`] does) and builds it,
    /// each part once.
    pub fn new(run: &RunConfig) -> Result<Self, RunError> {
        let Built { config, shaping, oracle, metrics, bonus } = run.clone().build_on(None)?;
        Ok(Self { config, shaping, oracle, metrics, bonus, world: World::default() })
    }

    /// The run of `run` on another oracle than its config's (a learned `U`, for
    /// example), in `world`; `run.oracle` is not used.
    pub fn with_world(run: &RunConfig, oracle: AnyOracle, world: World) -> Result<Self, RunError> {
        let Built { config, shaping, oracle, metrics, bonus } = run.clone().build_on(Some(oracle))?;
        Ok(Self { config, shaping, oracle, metrics, bonus, world })
    }

    /// The same run with another seed (`train.seed` and `learner.seed`): nothing
    /// is built again, since nothing built depends on the seed.
    pub fn with_seed(&self, seed: u64) -> Self {
        let mut run = self.clone();
        (run.config.train.seed, run.config.learner.seed) = (seed, seed);
        run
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
        &self.oracle
    }

    /// The shaping reward of the run's design.
    pub fn shaping(&self) -> &Shaping {
        &self.shaping
    }

    /// The exploration bonus added to each training transition's reward.
    pub fn bonus(&self) -> &Bonus {
        &self.bonus
    }

    /// The metrics of the plane, with the level set traced; an error in a world of
    /// another dimension (judged on its level surface, [`crate::surface`]).
    pub fn metrics(&self) -> Result<&Metrics<AnyOracle>, RunError> {
        self.metrics.as_ref().ok_or_else(|| {
            RunError::Config(crate::error::ConfigError::new(
                "env.dim",
                "2 for the plane's metrics, figures and recording (a world of higher dimension is the surface scenario, judged on its level surface: `cargo xtask reproduce surface`)",
                self.config.env.dim,
            ))
        })
    }

    /// Runs `eval_episodes` episodes of the frozen policy (a one-agent learner) on
    /// `dynamics`, from the evaluation's own random stream (the same starts every
    /// time).
    pub fn evaluate(&self, sac: &mut Sac, dynamics: Dynamics, policy: EvalPolicy) -> Result<Evaluation, RunError> {
        Ok(self.evaluate_until(sac, dynamics, policy, &|| false)?.expect("never stopped"))
    }

    /// [`Experiment::evaluate`], given up (`None`) as soon as `stop` says so; it
    /// is asked before every step.
    pub fn evaluate_until(
        &self,
        sac: &mut Sac,
        dynamics: Dynamics,
        policy: EvalPolicy,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<Evaluation>, RunError> {
        let evaluations = evaluate_all(&[self], std::slice::from_mut(sac), dynamics, policy, stop)?;
        Ok(evaluations.map(|mut e| e.pop().expect("one evaluation")))
    }
}
