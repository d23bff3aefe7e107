//! What a loop runs on: the real world, the first dataset, the loop's own settings
//! and each round's run config, checked as a whole before any work.

use std::path::Path;

use boxworld::{Dynamics, Rect, RegionWalk};
use glam::Vec2;
use oracle::{GpConfig, GpOracle};
use sac_flow::stream_seed;
use serde::{Deserialize, Serialize};

use crate::config::{RunConfig, merge, read_json};
use crate::error::{ConfigError, RunError};

/// One swirl of the real world's drift:
/// `d(s) = strength·exp(−‖s − c‖²/(2r²))·R₉₀(s − c)/r`, a rotation about `c`
/// that fades beyond the radius `r`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Swirl {
    /// Its center `c`.
    pub center: [f32; 2],
    /// Its radius `r`.
    pub radius: f32,
    /// Its strength (displacement per step at `‖s − c‖ = r`, times `e^{½}`).
    pub strength: f32,
}

/// The real world: the nominal box world plus a drift the learner never sees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    /// The swirls whose sum is the drift.
    pub swirls: Vec<Swirl>,
    /// A constant wind added everywhere (default none).
    #[serde(default)]
    pub wind: [f32; 2],
}

impl WorldConfig {
    /// The true drift at `s`.
    pub fn drift(&self, s: Vec2) -> Vec2 {
        let swirl = |w: &Swirl| {
            let r = s - Vec2::from_array(w.center);
            let fade = (-r.length_squared() / (2.0 * w.radius * w.radius)).exp();
            w.strength * fade * r.perp() / w.radius
        };
        self.swirls.iter().map(swirl).sum::<Vec2>() + Vec2::from_array(self.wind)
    }
}

/// How the first dataset `D_0` is collected: a random walk confined to a union of
/// rectangles, on the real world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetConfig {
    /// Where the behaviour policy stays.
    pub region: Vec<Rect>,
    /// Environments walking at once.
    pub envs: usize,
    /// Steps of each.
    pub steps: usize,
}

/// Everything a loop runs on: its own settings and, under `policy`, the run config
/// of each round's policy (everything but `oracle`, which the loop learns).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopConfig {
    /// Rounds of train → deploy (the data of the last deployment is fitted once
    /// more, for the final known area).
    pub rounds: usize,
    /// The real world.
    pub world: WorldConfig,
    /// The first dataset.
    pub dataset: DatasetConfig,
    /// The Gaussian process of the oracle (`prior_std` is 1: `U` is normalised).
    pub gp: GpConfig,
    /// Kernel width of the correction's regression.
    pub correction_bandwidth: f32,
    /// Pseudo-count of "no drift" in the correction: where the data weigh less
    /// than this, `ĝ` shrinks to zero.
    pub correction_prior: f32,
    /// Fraction of held-out transitions the calibrated bound covers.
    pub coverage: f32,
    /// Every this many-th transition of a dataset is held out for calibration.
    pub holdout_every: usize,
    /// `U_mid`: the level the policies orbit, and below which a state is known.
    pub u_mid: f32,
    /// The simulator's error `‖d(s) − ĝ_k(s)‖` past which a deployed step into `s`
    /// is unsafe: the model's mean step is that far from the real world's.
    pub unsafe_error: f32,
    /// Cells per axis of the tables of `U_k` and `ĝ_k`.
    pub grid_cells: usize,
    /// Episodes of each deployment.
    pub deploy_episodes: usize,
    /// Held-out real transitions per axis (a grid of starts, random actions) that
    /// check the bound over the whole box.
    pub check_per_axis: usize,
    /// Cells per axis of the grid that measures areas.
    pub area_cells: usize,
    /// The policy's run config (what a scenario's `RunConfig` holds but `oracle`);
    /// `shaping.u_mid` and `env.monitor.u_mid` are set from `u_mid`.
    pub policy: serde_json::Value,
}

/// The file of a loop's own settings in a profile's `frontier-loop/<task>/` folder.
pub const LOOP_FILE: &str = "loop.json";

impl LoopConfig {
    /// The loop of `design` in a profile's folder `dir`: `loop.json` with
    /// `<design>.json` (a run-config overlay, usually just `shaping`) merged onto
    /// its `policy`.
    pub fn from_profile(dir: &Path, design: &str) -> Result<Self, RunError> {
        let path = dir.join(LOOP_FILE);
        let value = read_json(&path)?;
        let mut config: LoopConfig = crate::config::from_json(value)
            .map_err(|e| RunError::ConfigFile { path: path.clone(), problem: format!("not a loop config: {e}") })?;
        let overlay = read_json(&dir.join(format!("{design}.json")))?;
        merge(&mut config.policy, overlay);
        config.validate()?;
        Ok(config)
    }

    /// Checks every field, and that the policy's run config is one, before any work.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let count = |field: &str, x: usize, lo: usize, hi: usize| {
            if (lo..=hi).contains(&x) { Ok(()) } else { Err(ConfigError::new(field, format!("{lo} to {hi}"), x)) }
        };
        let positive = |field: &str, x: f32| {
            if x.is_finite() && x > 0.0 { Ok(()) } else { Err(ConfigError::new(field, "a finite number > 0", x)) }
        };
        count("rounds", self.rounds, 1, 64)?;
        count("dataset.envs", self.dataset.envs, 1, 1 << 16)?;
        count("dataset.steps", self.dataset.steps, 1, 1 << 20)?;
        count("holdout_every", self.holdout_every, 2, 1 << 16)?;
        count("grid_cells", self.grid_cells, 3, 4096)?;
        count("deploy_episodes", self.deploy_episodes, 1, 1 << 16)?;
        count("check_per_axis", self.check_per_axis, 2, 4096)?;
        count("area_cells", self.area_cells, 2, 4096)?;
        positive("correction_bandwidth", self.correction_bandwidth)?;
        if !(self.correction_prior.is_finite() && self.correction_prior >= 0.0) {
            return Err(ConfigError::new("correction_prior", "a finite number >= 0", self.correction_prior));
        }
        if !(self.coverage > 0.0 && self.coverage <= 1.0) {
            return Err(ConfigError::new("coverage", "a fraction in (0, 1]", self.coverage));
        }
        positive("unsafe_error", self.unsafe_error)?;
        if !(self.u_mid > 0.0 && self.u_mid < 1.0) {
            return Err(ConfigError::new("u_mid", "a level in (0, 1) (U is normalised)", self.u_mid));
        }
        if self.gp.prior_std != 1.0 {
            return Err(ConfigError::new("gp.prior_std", "1 (the loop's U is σ/σ_f, in [0, 1])", self.gp.prior_std));
        }
        for (i, s) in self.world.swirls.iter().enumerate() {
            positive(&format!("world.swirls[{i}].radius"), s.radius)?;
            if !s.strength.is_finite() || s.center.iter().any(|c| !c.is_finite()) {
                return Err(ConfigError::new(format!("world.swirls[{i}]"), "finite numbers", format!("{s:?}")));
            }
        }
        GpOracle::fit(self.gp, 2, &[0.5, 0.5]).map_err(|e| ConfigError::new("gp", "valid hyperparameters", e))?;
        RegionWalk::new(self.dataset.region.clone(), 0.1, 0)
            .map_err(|e| ConfigError::new("dataset.region", "rectangles inside the box", e))?;
        self.run_config(0, 0)?.resolved_without_oracle()?;
        Ok(())
    }

    /// The policy's run config for `round` of `seed`: `policy` with the level set
    /// and the seeds filled in.
    pub fn run_config(&self, seed: u64, round: usize) -> Result<RunConfig, ConfigError> {
        let mut value = self.policy.clone();
        if !value.is_object() {
            return Err(ConfigError::new("policy", "an object (a run config without `oracle`)", &value));
        }
        if value.get("oracle").is_some() {
            return Err(ConfigError::new("policy.oracle", "left out: the loop learns the oracle", "a value"));
        }
        // Any built-in oracle stands in for the learned one in the run config: it is
        // replaced before anything is built.
        value["oracle"] = serde_json::to_value(oracle::OracleConfig::default()).expect("a config serialises");
        let mut run: RunConfig = crate::config::from_json(value)
            .map_err(|e| ConfigError::new("policy", "a run config without `oracle`", e))?;
        run.shaping = run.shaping.with_u_mid(self.u_mid);
        run.env.monitor.u_mid = self.u_mid;
        run.env.dynamics = Dynamics::Simulator;
        run.train.seed = stream_seed(seed, "policy-envs", round as u64);
        run.learner.seed = stream_seed(seed, "policy-learner", round as u64);
        Ok(run)
    }
}
