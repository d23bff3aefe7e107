//! The aggregate run configuration (`RunConfig`) and its check as a whole: every
//! field is validated, and the settings that two sections share are reconciled,
//! before any work starts. Errors name the field by its full path
//! (`train.n_envs: must be at least 1, got 0`).

use boxworld::{BoxWorldConfig, MonitorConfig};
use oracle::{AnyOracle, Oracle, OracleConfig};
use sac_flow::SacConfig;
use serde::{Deserialize, Serialize};
use shaping::{Shaping, ShapingConfig, SkewMatrix};

use crate::error::{ConfigError, RunError};
use crate::metrics::{Metrics, MetricsConfig, MetricsError};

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
    /// How the learning rates change over training (`constant`).
    pub lr_schedule: LrSchedule,
    /// Write a checkpoint every this many updates (0: only when stopped and at the
    /// end). A checkpoint holds everything a run needs to continue exactly
    /// (`--resume`); the replay buffer dominates its size.
    pub checkpoint_every_updates: usize,
}

/// How the learner's learning rates change over the updates of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// The configured rates throughout.
    #[default]
    Constant,
    /// Every rate falls linearly from its configured value to zero over the run's
    /// updates, so that the final policy is a settled one rather than a snapshot
    /// of a moving target.
    Linear,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            n_envs: 16,
            env_steps: 45_000,
            warmup_steps: 5_000,
            updates_per_step: 8,
            eval_every_updates: 5_000,
            eval_episodes: 16,
            seed: 0,
            lr_schedule: LrSchedule::Constant,
            checkpoint_every_updates: 5_000,
        }
    }
}

/// What the Rerun recording and the figures show.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Cells per axis of the `U` heat map.
    pub heat_resolution: usize,
    /// Field arrows per axis (0: none).
    pub arrows_per_axis: usize,
    /// Record the mean training statistics (losses, α, entropy) every this many
    /// updates (0: never).
    pub log_every_updates: usize,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self { heat_resolution: 256, arrows_per_axis: 20, log_every_updates: 250 }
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
    /// An exploration bonus that depends on what the run has visited (none when
    /// absent; `config.json` then leaves it out).
    #[serde(default, skip_serializing_if = "crate::train::bonus::BonusConfig::is_none")]
    pub bonus: crate::train::bonus::BonusConfig,
    /// A safety constraint learned by Lagrangian relaxation (none when absent;
    /// `config.json` then leaves it out).
    #[serde(default, skip_serializing_if = "crate::train::constraint::ConstraintConfig::is_none")]
    pub constraint: crate::train::constraint::ConstraintConfig,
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
    /// The recording and the figures.
    #[serde(default)]
    pub record: RecordConfig,
}

/// A run config resolved, checked and built ([`RunConfig::build_on`]).
pub(crate) struct Built {
    /// The resolved config.
    pub config: RunConfig,
    /// The reward.
    pub shaping: Shaping,
    /// The oracle `U`.
    pub oracle: AnyOracle,
    /// The metrics of the plane, with the level set traced (`None` in a world of
    /// another dimension, judged on its level surface by [`crate::surface`]).
    pub metrics: Option<Metrics<AnyOracle>>,
    /// The exploration bonus, with what it needs of the oracle.
    pub bonus: crate::train::bonus::Bonus,
}

/// The matrix `W` the metrics measure speed along the level set with: the
/// vector field's own, or the paper's rotation for the other designs.
fn rotation_of(shaping: &Shaping) -> SkewMatrix {
    match shaping {
        Shaping::VectorField(v) => v.w.clone(),
        Shaping::StateIntrinsic(_) | Shaping::Pessimistic(_) | Shaping::None => SkewMatrix::planar(),
    }
}

/// Upper bounds on sizes, far above any sensible run, so that a typo fails with a
/// clear error instead of an allocation abort: environments or evaluation
/// episodes in one batch, the learner's batch, the replay buffer, network widths,
/// flow blocks and grid resolutions. Each maximum, with the other fields at their
/// defaults, is a run that fits in 16 GB; what a combination of large values
/// needs is estimated before any work (`train::memory`) and refused when it
/// exceeds what the machine has.
pub mod limits {
    /// Environments stepped together in training (`train.n_envs`).
    pub const ENVS: usize = 1 << 20;
    /// Evaluation episodes (`train.eval_episodes`): each keeps every step.
    pub const EVAL_EPISODES: usize = 1 << 16;
    /// Gradient updates per batch step.
    pub const UPDATES_PER_STEP: usize = 1 << 12;
    /// The learner's sizes, checked by the learner's own config.
    pub use sac_flow::limits::{BATCH, BLOCKS, REPLAY, WIDTH};
    /// Cells per axis of a grid (`metrics.grid_resolution`, `record.heat_resolution`, `record.arrows_per_axis`).
    pub const GRID: usize = 1 << 13;
    /// Level-set sample points per component (`metrics.coverage_points`).
    pub const POINTS: usize = 1 << 20;
}

pub use metrics::files::merge;

/// The file name of what a profile's designs share in one scenario folder.
pub const SCENARIO_FILE: &str = "scenario.json";

/// A config file's JSON (a key named twice in one object is refused, with its
/// line: `metrics::files::parse_json`).
pub(crate) fn read_json(path: &std::path::Path) -> Result<serde_json::Value, RunError> {
    let text = std::fs::read_to_string(path).map_err(|e| RunError::io(path, e))?;
    metrics::files::parse_json(&text)
        .map_err(|e| RunError::ConfigFile { path: path.into(), problem: format!("not valid JSON: {e}") })
}

/// `value` read as a `T`, or what is wrong with it, led by the path of the field
/// at fault (`train.n_envs: invalid type: string "8", expected usize`).
pub(crate) fn from_json<T: serde::de::DeserializeOwned>(value: serde_json::Value) -> Result<T, String> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        if path == "." { e.into_inner().to_string() } else { format!("{path}: {}", e.into_inner()) }
    })
}

fn at_least(field: &str, x: usize, lo: usize, hi: usize) -> Result<(), ConfigError> {
    if x < lo || x > hi {
        return Err(ConfigError::new(field, format!("at least {lo} and at most {hi}"), x));
    }
    Ok(())
}

fn positive(field: &str, x: f32) -> Result<(), ConfigError> {
    if !(x.is_finite() && x > 0.0) {
        return Err(ConfigError::new(field, "a finite number > 0", x));
    }
    Ok(())
}

fn non_negative(field: &str, x: f32) -> Result<(), ConfigError> {
    if !(x.is_finite() && x >= 0.0) {
        return Err(ConfigError::new(field, "a finite number ≥ 0", x));
    }
    Ok(())
}

impl RunConfig {
    /// The run config of `design` in a profile's scenario folder `dir`
    /// (`configs/<profile>/<scenario>/`): [`RunConfig::profile_json`], read.
    pub fn from_profile(dir: &std::path::Path, design: &str) -> Result<Self, RunError> {
        let (value, source) = Self::profile_json(dir, design)?;
        from_json(value).map_err(|e| RunError::ConfigFile {
            path: dir.join(format!("{design}.json")),
            problem: format!("{source} is not a valid run config: {e}"),
        })
    }

    /// The JSON of `design`'s run config in a profile's scenario folder `dir`:
    /// `scenario.json`, what the designs share, with `<design>.json` merged onto
    /// it ([`merge`]); without a `scenario.json`, `<design>.json` is the whole
    /// config. Also says which files it came from.
    pub fn profile_json(dir: &std::path::Path, design: &str) -> Result<(serde_json::Value, String), RunError> {
        let path = dir.join(format!("{design}.json"));
        let overlay = read_json(&path)?;
        Ok(match dir.join(SCENARIO_FILE) {
            scenario if scenario.is_file() => {
                let mut base = read_json(&scenario)?;
                merge(&mut base, overlay);
                (base, format!("{} with {} merged onto it", scenario.display(), path.display()))
            }
            _ => (overlay, path.display().to_string()),
        })
    }

    /// The scenario the run's task makes it: goal-directed with a goal, pure
    /// exploration without.
    pub fn scenario(&self) -> metrics::Scenario {
        match self.env.task {
            boxworld::TaskConfig::GoalDirected { .. } => metrics::Scenario::GoalDirected,
            boxworld::TaskConfig::PureExploration => metrics::Scenario::PureExploration,
        }
    }

    /// The target level `U_mid`: the shaping reward's, or the environment
    /// monitor's when the run has no shaping.
    pub fn u_mid(&self) -> f32 {
        self.shaping.u_mid().unwrap_or(self.env.monitor.u_mid)
    }

    /// This configuration with the settings that two sections share made one:
    /// the learner's `action_limit` and `bootstrap_at_horizon` are the
    /// environment's, and the environment monitor's `u_mid`, `band` and
    /// `unsafe_margin` are the shaping's and the metrics'. A copy that was set to
    /// something else than its default and disagrees with the setting it copies is
    /// an error that names both fields, never silently overwritten. The result is
    /// checked as a whole, every field and the level set of its oracle, on the one
    /// path that also builds a run ([`crate::train::Experiment::new`]); it is what
    /// a run saves as `config.json`, and resolving it again changes nothing.
    pub fn resolved(self) -> Result<Self, ConfigError> {
        Ok(self.build_on(None)?.config)
    }

    /// The one path from a config to what runs it ([`crate::train::Experiment`]):
    /// the shared settings made one, every field checked, and the oracle (its
    /// own, or `oracle` where the caller learned one), the reward and the
    /// metrics, with the level set traced, each built exactly once. Whatever would
    /// fail later fails here, before any training.
    pub(crate) fn build_on(self, oracle: Option<AnyOracle>) -> Result<Built, ConfigError> {
        let run = self.shared_made_one()?;
        let oracle = match oracle {
            Some(oracle) => oracle,
            None => run.oracle.build().map_err(ConfigError::of)?,
        };
        let shaping = run.shaping.build(run.env.dim).map_err(ConfigError::of)?;
        run.check_fields()?;
        if oracle.dim() != run.env.dim {
            return Err(ConfigError::new(
                "oracle",
                format!("an oracle of env.dim = {} dimensions", run.env.dim),
                format!("{} dimensions", oracle.dim()),
            ));
        }
        let metrics =
            if run.env.dim == 2 { Some(run.metrics_on(oracle.clone(), &rotation_of(&shaping))?) } else { None };
        let bonus = run.bonus.build(&oracle)?;
        Ok(Built { config: run, shaping, oracle, metrics, bonus })
    }

    /// [`RunConfig::resolved`] for a run whose oracle is learned later (the
    /// frontier loop's policies): every check but the oracle's and its level set's.
    pub(crate) fn resolved_without_oracle(self) -> Result<Self, ConfigError> {
        let run = self.shared_made_one()?;
        run.shaping.build(run.env.dim).map_err(ConfigError::of)?;
        run.check_fields()?;
        Ok(run)
    }

    /// The shared settings made one (the first half of [`RunConfig::resolved`]).
    fn shared_made_one(mut self) -> Result<Self, ConfigError> {
        let default = SacConfig::default();
        // The environment's `f32` read back as the decimal it was written as
        // (`0.1`, not `0.10000000149011612`), so `config.json` shows what the user wrote.
        let env_limit: f64 = self.env.action_limit.to_string().parse().expect("a float's decimal parses");
        let learner_limit = self.learner.action_limit;
        if learner_limit as f32 != self.env.action_limit && learner_limit != default.action_limit {
            return Err(ConfigError {
                field: "learner.action_limit".into(),
                problem: format!(
                    "is {learner_limit} but env.action_limit is {env_limit}: the environment's limit is the one actions are clipped to; leave learner.action_limit out"
                ),
            });
        }
        self.learner.action_limit = env_limit;
        let bootstrap = self.env.bootstraps_at_horizon();
        if self.learner.bootstrap_at_horizon != bootstrap
            && self.learner.bootstrap_at_horizon != default.bootstrap_at_horizon
        {
            return Err(ConfigError {
                field: "learner.bootstrap_at_horizon".into(),
                problem: format!(
                    "is {} but env.bootstrap_at_horizon makes it {bootstrap}: set it in env.bootstrap_at_horizon only",
                    self.learner.bootstrap_at_horizon
                ),
            });
        }
        self.learner.bootstrap_at_horizon = bootstrap;
        // The environment's per-episode monitor counts with the shaping's level and
        // the metrics' thresholds.
        let default = MonitorConfig::default();
        let u_mid = self.u_mid();
        let monitor = &mut self.env.monitor;
        for (field, ours, default, theirs, source) in [
            ("env.monitor.u_mid", &mut monitor.u_mid, default.u_mid, u_mid, "shaping.u_mid"),
            ("env.monitor.band", &mut monitor.band, default.band, self.metrics.band, "metrics.band"),
            (
                "env.monitor.unsafe_margin",
                &mut monitor.unsafe_margin,
                default.unsafe_margin,
                self.metrics.unsafe_margin,
                "metrics.unsafe_margin",
            ),
        ] {
            if *ours != theirs && *ours != default {
                return Err(ConfigError {
                    field: field.into(),
                    problem: format!("is {ours} but {source} is {theirs}: set {source} only"),
                });
            }
            *ours = theirs;
        }
        Ok(self)
    }

    /// The metrics of this run on `oracle`, measuring speed with `w`, with the
    /// level set traced; an empty level set is an error of `shaping.u_mid`.
    fn metrics_on(&self, oracle: AnyOracle, w: &SkewMatrix) -> Result<Metrics<AnyOracle>, ConfigError> {
        Metrics::new(oracle, self.u_mid(), w, self.metrics).map_err(|e| match e {
            MetricsError::EmptyLevelSet(u) | MetricsError::Oracle(oracle::OracleError::EmptyLevelSet { u_mid: u }) => {
                ConfigError {
                    // The field the level came from: the monitor's when there is no shaping.
                    field: if self.shaping.u_mid().is_some() { "shaping.u_mid" } else { "env.monitor.u_mid" }.into(),
                    problem: format!(
                        "the level set U = {u} is empty in [0, 1]²: choose a level inside the range of the oracle"
                    ),
                }
            }
            other => ConfigError { field: "metrics".into(), problem: other.to_string() },
        })
    }

    /// The checks of every field that building the oracle, the reward and the
    /// metrics does not make, and that the shared settings agree.
    fn check_fields(&self) -> Result<(), ConfigError> {
        self.bonus.validate()?;
        self.constraint.validate()?;
        let m = &self.metrics;
        positive("metrics.band", m.band)?;
        non_negative("metrics.unsafe_margin", m.unsafe_margin)?;
        positive("metrics.coverage_radius", m.coverage_radius)?;
        non_negative("metrics.parking_speed", m.parking_speed)?;
        at_least("metrics.coverage_points", m.coverage_points, 1, limits::POINTS)?;
        at_least("metrics.grid_resolution", m.grid_resolution, 2, limits::GRID)?;
        self.env.validate().map_err(ConfigError::of)?;
        self.learner.validate().map_err(ConfigError::of)?;
        if self.env.dim != 2 {
            // Beyond the plane the constraint, built on a grid over [0, 1]², does
            // not apply (the bonuses say which of them do when they are built), and
            // the evaluation is the surface's at deployment.
            if !self.constraint.is_none() {
                return Err(ConfigError::new("constraint", "none in a world of env.dim ≠ 2", self.env.dim));
            }
            if self.train.eval_every_updates != 0 {
                return Err(ConfigError::new(
                    "train.eval_every_updates",
                    "0 in a world of env.dim ≠ 2 (its policies are judged on the level surface at deployment)",
                    self.train.eval_every_updates,
                ));
            }
        }

        let t = &self.train;
        at_least("train.n_envs", t.n_envs, 1, limits::ENVS)?;
        at_least("train.env_steps", t.env_steps, 1, usize::MAX / 2)?;
        at_least("train.updates_per_step", t.updates_per_step, 1, limits::UPDATES_PER_STEP)?;
        at_least("train.eval_episodes", t.eval_episodes, 1, limits::EVAL_EPISODES)?;
        if t.warmup_steps >= t.env_steps {
            return Err(ConfigError::new(
                "train.warmup_steps",
                format!("below train.env_steps ({}), or the learner never acts", t.env_steps),
                t.warmup_steps,
            ));
        }
        // Each step moves all `n_envs` environments, so the learner acts in
        // ⌈env_steps/n_envs⌉ − ⌈warmup_steps/n_envs⌉ steps: none when both round up
        // to the same step, and a run would end with no update at all.
        if crate::train::total_updates(t) == 0 {
            return Err(ConfigError::new(
                "train.env_steps",
                format!(
                    "enough steps for one update after the warm-up: with train.n_envs {} every step moves {} \
                     environments, and train.warmup_steps {} already takes step {} of {}; raise env_steps above {} \
                     or lower n_envs",
                    t.n_envs,
                    t.n_envs,
                    t.warmup_steps,
                    t.warmup_steps.div_ceil(t.n_envs),
                    t.env_steps.div_ceil(t.n_envs),
                    t.warmup_steps.div_ceil(t.n_envs) * t.n_envs,
                ),
                t.env_steps,
            ));
        }

        let l = &self.learner;
        if self.env.action_limit != l.action_limit as f32 {
            return Err(ConfigError {
                field: "learner.action_limit".into(),
                problem: format!(
                    "is {} but env.action_limit is {}: they must agree (RunConfig::resolved makes them one)",
                    l.action_limit, self.env.action_limit
                ),
            });
        }

        let monitor = &self.env.monitor;
        for (field, ours, other, theirs) in [
            ("env.monitor.u_mid", monitor.u_mid, "shaping.u_mid", self.u_mid()),
            ("env.monitor.band", monitor.band, "metrics.band", m.band),
            ("env.monitor.unsafe_margin", monitor.unsafe_margin, "metrics.unsafe_margin", m.unsafe_margin),
        ] {
            if ours != theirs {
                return Err(ConfigError {
                    field: field.into(),
                    problem: format!(
                        "is {ours} but {other} is {theirs}: they must agree (RunConfig::resolved makes them one)"
                    ),
                });
            }
        }

        let r = &self.record;
        at_least("record.heat_resolution", r.heat_resolution, 2, limits::GRID)?;
        at_least("record.arrows_per_axis", r.arrows_per_axis, 0, limits::GRID)?;

        Ok(())
    }
}
