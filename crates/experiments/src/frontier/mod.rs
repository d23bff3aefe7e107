//! The deploy → collect → retrain loop (`docs/frontier-loop.md`): a simulator and
//! an uncertainty oracle learned from data, a policy trained in that simulator
//! with a shaped reward on the oracle, deployed frozen on a "real" world the
//! learner never sees, and what it collected added to the data of the next round.
//!
//! Round `k` of one design, from the dataset `D_k` of real transitions `(s, a, s')`:
//!
//! 1. **Fit.** Every `holdout_every`-th transition is held out for calibration, the
//!    rest fit the model: the simulator's correction `ĝ_k(s)` (kernel regression of
//!    the residuals `s' − clip(s + a)`, shrunk to zero where there are no data) and
//!    the oracle `U_k(s) = σ_k(s)/σ_f`, the posterior standard deviation of a
//!    Gaussian process over the fitted states, normalised to `[0, 1]`: 0 where the
//!    data are dense, 1 far from them. Both are tabulated on a grid.
//! 2. **Calibrate.** The smallest `c_k` with `‖(s' − clip(s + a)) − ĝ_k(s)‖ ≤ c_k·U_k(s)`
//!    on a fraction `coverage` of the held-out transitions: `c_k·U_k` is the bound on
//!    the simulator's error. (Deployments measure the error as
//!    `‖s' − clip(s + a + ĝ_k(s))‖`, which differs only where a wall clips the step.)
//! 3. **Train** a policy in the simulator (nominal step plus `ĝ_k`) with the design's
//!    reward on `U_k`, at the level `U_mid` (the rule: halfway between known, 0, and
//!    unknown, 1).
//! 4. **Deploy** it frozen on the real world (nominal step plus the true drift) for
//!    `deploy_episodes` episodes, and add what it visited to `D_{k+1}`.
//!
//! Each round is measured (known area, the simulator's true error, new area, unsafe
//! steps, the bound's hit rate on held-out real transitions, task success) and
//! written before the next starts.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use boxworld::{Batch, BoxWorldConfig, Drift, Dynamics, Rect, RegionWalk, TimeEmbedding, Transitions};
use glam::Vec2;
use oracle::{AnyOracle, GpConfig, GpOracle, GridOracle, Oracle, calibrate};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use sac_flow::{Sac, stream_seed};
use serde::{Deserialize, Serialize};
use shaping::Shaping;

use crate::config::{RunConfig, merge};
use crate::error::{ConfigError, RunError};
use crate::rundir::write_atomic;
use crate::train::{self, Experiment, World};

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
        let read = |path: PathBuf| -> Result<serde_json::Value, RunError> {
            let text = std::fs::read_to_string(&path).map_err(|e| RunError::io(&path, e))?;
            serde_json::from_str(&text)
                .map_err(|e| RunError::ConfigFile { path: path.clone(), problem: format!("not valid JSON: {e}") })
        };
        let path = dir.join(LOOP_FILE);
        let value = read(path.clone())?;
        let mut config: LoopConfig = serde_json::from_value(value)
            .map_err(|e| RunError::ConfigFile { path: path.clone(), problem: format!("not a loop config: {e}") })?;
        let overlay = read(dir.join(format!("{design}.json")))?;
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
        let mut run: RunConfig = serde_json::from_value(value)
            .map_err(|e| ConfigError::new("policy", "a run config without `oracle`", e.to_string()))?;
        run.shaping = run.shaping.with_u_mid(self.u_mid);
        run.env.monitor.u_mid = self.u_mid;
        run.env.dynamics = Dynamics::Simulator;
        run.train.seed = stream_seed(seed, "policy-envs", round as u64);
        run.learner.seed = stream_seed(seed, "policy-learner", round as u64);
        Ok(run)
    }
}

/// What one round measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoundMetrics {
    /// The round `k` (`D_k` was fitted).
    pub round: usize,
    /// Transitions in `D_k`.
    pub transitions: usize,
    /// Fraction of the box with `U_k < U_mid`.
    pub known_area: f64,
    /// Mean of `‖d(s) − ĝ_k(s)‖` over the area grid: the simulator's true error.
    pub sim_error: f64,
    /// The calibrated scale `c_k` of the bound `c_k·U_k`.
    pub bound_scale: f32,
    /// Fraction of held-out real transitions (a grid of starts over the box, random
    /// actions) where the bound held.
    pub bound_hit_rate: f64,
    /// Assumption 1 on the learned `U_k`: the smallest `‖∇U_k‖` on the level set
    /// `U_k = U_mid` (none if the level set is empty). Positive: `U_mid` is a
    /// regular value, and the level set a union of smooth curves.
    pub level_set_min_grad: Option<f32>,
    /// Fraction of the area grid's cells the round's deployment visited and `D_k`
    /// had not (none in the last round, which is not deployed).
    pub new_area: f64,
    /// Fraction of the deployed steps where the simulator's error exceeded the
    /// bound `c_k·U_k(s)`.
    pub unsafe_fraction: f64,
    /// Fraction of deployed episodes that reached the goal (goal-directed only).
    pub success: Option<f64>,
    /// Deployed steps.
    pub deployed_steps: usize,
}

/// The fitted model of one round.
#[derive(Debug, Clone)]
pub struct Model {
    /// `U_k`, tabulated.
    pub u: GridOracle,
    /// `ĝ_k`, tabulated.
    pub correction: Drift,
    /// `c_k`.
    pub bound_scale: f32,
    /// The Gaussian process behind `U_k`.
    pub gp: GpOracle,
}

/// `s' − clip(s + a)` of transition `k`, and whether the step stayed off the walls
/// (a clipped step says little about the drift).
fn residual(data: &Transitions, k: usize, limit: f32) -> (Vec2, bool) {
    let (s, a, n) = (data.states(), data.actions(), data.next_states());
    let s0 = Vec2::new(s[2 * k], s[2 * k + 1]);
    let a = Vec2::new(a[2 * k], a[2 * k + 1]).clamp(Vec2::splat(-limit), Vec2::splat(limit));
    let sn = Vec2::new(n[2 * k], n[2 * k + 1]);
    let free = sn.cmpgt(Vec2::ZERO).all() && sn.cmplt(Vec2::ONE).all();
    (sn - (s0 + a).clamp(Vec2::ZERO, Vec2::ONE), free)
}

/// Fits the model of one round to `data` (see the module docs).
pub fn fit(config: &LoopConfig, data: &Transitions, limit: f32) -> Result<Model, RunError> {
    let n = data.len();
    let (mut fit_states, mut fit_points, mut fit_residuals) = (Vec::new(), Vec::new(), Vec::new());
    let (mut held_states, mut held_k) = (Vec::new(), Vec::new());
    for k in 0..n {
        let s = &data.states()[2 * k..2 * k + 2];
        if k % config.holdout_every == config.holdout_every - 1 {
            held_states.extend_from_slice(s);
            held_k.push(k);
        } else {
            fit_states.extend_from_slice(s);
            let (r, free) = residual(data, k, limit);
            if free {
                fit_points.push(Vec2::new(s[0], s[1]));
                fit_residuals.push(r);
            }
        }
    }
    let gp = GpOracle::fit(config.gp, 2, &fit_states)?;
    let cells = [config.grid_cells; 2];
    let u = GridOracle::sample([0.0, 0.0], [1.0, 1.0], cells, |s| gp.value(&s.to_array()))?;
    let h2 = 2.0 * config.correction_bandwidth * config.correction_bandwidth;
    let correction = Drift::sample(config.grid_cells, |s| {
        let (mut sum, mut weight) = (Vec2::ZERO, config.correction_prior);
        for (p, r) in fit_points.iter().zip(&fit_residuals) {
            let w = (-(s - *p).length_squared() / h2).exp();
            sum += w * *r;
            weight += w;
        }
        if weight > 0.0 { sum / weight } else { Vec2::ZERO }
    })?;
    let held_errors: Vec<f32> = held_k
        .iter()
        .map(|&k| {
            let (r, _) = residual(data, k, limit);
            let s = Vec2::new(data.states()[2 * k], data.states()[2 * k + 1]);
            (r - correction.at(s)).length()
        })
        .collect();
    let (bound_scale, _) = calibrate(&u, &held_states, &held_errors, config.coverage)?;
    Ok(Model { u, correction, bound_scale, gp })
}

/// The simulator's error of one real step: how far it ended from the simulator's
/// mean prediction `clip(s + clip(a) + ĝ(s))`.
fn step_error(model: &Model, s: Vec2, a: Vec2, s_next: Vec2, limit: f32) -> f32 {
    let a = a.clamp(Vec2::splat(-limit), Vec2::splat(limit));
    (s_next - (s + a + model.correction.at(s)).clamp(Vec2::ZERO, Vec2::ONE)).length()
}

/// The cells of an `m × m` grid over the box that `states` (flat `[x, y, …]`) visit.
fn cells(states: &[f32], m: usize) -> HashSet<(usize, usize)> {
    let cell = |x: f32| ((x * m as f32) as usize).min(m - 1);
    states.chunks_exact(2).map(|p| (cell(p[0]), cell(p[1]))).collect()
}

/// What a deployment collected.
pub struct Deployment {
    /// The transitions of every episode up to its end.
    pub data: Transitions,
    /// Steps where the simulator's error exceeded the bound.
    pub unsafe_steps: usize,
    /// Episodes that reached the goal.
    pub successes: usize,
    /// Each episode's visited states.
    pub paths: Vec<Vec<Vec2>>,
}

/// Runs `episodes` episodes of the frozen policy `sac` on the real world from the
/// deployment's random stream, one episode per environment.
pub fn deploy(
    sac: &mut Sac,
    env: &BoxWorldConfig,
    model: &Model,
    world: &Drift,
    episodes: usize,
    seed: u64,
) -> Result<Deployment, RunError> {
    let env = BoxWorldConfig { dynamics: Dynamics::Simulator, ..env.clone() };
    let limit = env.action_limit;
    let mut batch = Batch::new(env.clone(), AnyOracle::Grid(model.u.clone()), Shaping::None, episodes, seed)?;
    batch.set_drift(Some(world.clone()));
    let mut data = Transitions::new(2);
    let (mut unsafe_steps, mut successes) = (0, 0);
    let mut paths: Vec<Vec<Vec2>> = batch.positions().chunks(2).map(|p| vec![Vec2::new(p[0], p[1])]).collect();
    let mut ended = vec![false; episodes];
    let mut obs = batch.obs().to_vec();
    for _ in 0..env.horizon {
        let before = batch.positions().to_vec();
        let actions = sac.act(&obs, true)?;
        batch.step(&actions)?;
        let od = batch.obs_dim();
        for k in 0..episodes {
            if ended[k] {
                continue;
            }
            let fin = &batch.final_obs()[k * od..k * od + 2];
            let (s, a, sn) = (
                Vec2::new(before[2 * k], before[2 * k + 1]),
                Vec2::new(actions[2 * k], actions[2 * k + 1]),
                Vec2::new(fin[0], fin[1]),
            );
            data.push_batch(&s.to_array(), &a.to_array(), &sn.to_array()).expect("finite values");
            paths[k].push(sn);
            if step_error(model, s, a, sn, limit) > model.bound_scale * model.u.value(&s.to_array()) {
                unsafe_steps += 1;
            }
            if batch.terminated()[k] {
                successes += 1;
            }
            ended[k] = batch.terminated()[k] || batch.truncated()[k];
        }
        obs.copy_from_slice(batch.obs());
    }
    Ok(Deployment { data, unsafe_steps, successes, paths })
}

/// Fraction of held-out real transitions where the bound holds: starts on a grid
/// over the box, uniform random actions, one real step each.
fn bound_hit_rate(
    config: &LoopConfig,
    model: &Model,
    world: &Drift,
    env: &BoxWorldConfig,
    seed: u64,
) -> Result<f64, RunError> {
    let m = config.check_per_axis;
    let limit = env.action_limit;
    let check_env =
        BoxWorldConfig { dynamics: Dynamics::Simulator, time_embedding: TimeEmbedding::None, ..env.clone() };
    let mut batch = Batch::new(check_env, AnyOracle::Grid(model.u.clone()), Shaping::None, m * m, seed)?;
    batch.set_drift(Some(world.clone()));
    let starts: Vec<f32> =
        (0..m * m).flat_map(|k| [((k % m) as f32 + 0.5) / m as f32, ((k / m) as f32 + 0.5) / m as f32]).collect();
    batch.reset_to(&starts)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let actions: Vec<f32> = (0..2 * m * m).map(|_| rng.random_range(-limit..=limit)).collect();
    batch.step(&actions)?;
    let held = (0..m * m)
        .filter(|&k| {
            let s = Vec2::new(starts[2 * k], starts[2 * k + 1]);
            let a = Vec2::new(actions[2 * k], actions[2 * k + 1]);
            let sn = Vec2::new(batch.final_obs()[2 * k], batch.final_obs()[2 * k + 1]);
            step_error(model, s, a, sn, limit) <= model.bound_scale * model.u.value(&s.to_array())
        })
        .count();
    Ok(held as f64 / (m * m) as f64)
}

/// The round's fit metrics (everything but what a deployment adds).
fn measure(
    config: &LoopConfig,
    round: usize,
    data: &Transitions,
    model: &Model,
    world: &WorldConfig,
    hit: f64,
) -> RoundMetrics {
    let m = config.area_cells;
    let centers = (0..m * m).map(|k| Vec2::new(((k % m) as f32 + 0.5) / m as f32, ((k / m) as f32 + 0.5) / m as f32));
    let (mut known, mut error) = (0usize, 0.0_f64);
    for s in centers {
        known += (model.u.value(&s.to_array()) < config.u_mid) as usize;
        error += f64::from((world.drift(s) - model.correction.at(s)).length());
    }
    // Assumption 1, checked with g0 = 0: the report's smallest gradient is the number.
    let regular = oracle::check_regularity(&model.u, config.u_mid, 0.0, &oracle::LevelSetGrid::unit_square(128)).ok();
    RoundMetrics {
        round,
        transitions: data.len(),
        known_area: known as f64 / (m * m) as f64,
        sim_error: error / (m * m) as f64,
        bound_scale: model.bound_scale,
        bound_hit_rate: hit,
        level_set_min_grad: regular.map(|r| r.min_grad_norm),
        new_area: 0.0,
        unsafe_fraction: 0.0,
        success: None,
        deployed_steps: 0,
    }
}

/// One round's record: its metrics and, where it was deployed, the paths.
#[derive(Debug, Clone)]
pub struct Round {
    /// The metrics.
    pub metrics: RoundMetrics,
    /// The fitted model.
    pub model: Model,
    /// The deployed episodes' paths (empty for the last round).
    pub paths: Vec<Vec<Vec2>>,
}

/// Where a loop reports its progress.
pub trait LoopObserver {
    /// A line of progress (a round started, trained, deployed).
    fn line(&mut self, _line: &str) {}
    /// Training progress of the current round's policy.
    fn train_step(&mut self, _env_steps: usize, _total: usize) {}
}

struct TrainProgress<'a, O: LoopObserver> {
    observer: &'a mut O,
    total: usize,
}

impl<O: LoopObserver> train::Observer for TrainProgress<'_, O> {
    fn step(&mut self, env_steps: usize, _updates: u64) {
        self.observer.train_step(env_steps, self.total);
    }
}

/// The first dataset `D_0` of `seed`: the behaviour random walk on the real world.
pub fn first_dataset(config: &LoopConfig, world: &Drift, seed: u64) -> Result<Transitions, RunError> {
    let env = BoxWorldConfig { time_embedding: TimeEmbedding::None, ..Default::default() };
    let mut batch = Batch::new(
        env.clone(),
        oracle::OracleConfig::default().build()?,
        Shaping::None,
        config.dataset.envs,
        stream_seed(seed, "d0-envs", 0),
    )?;
    batch.set_drift(Some(world.clone()));
    let mut walk = RegionWalk::new(config.dataset.region.clone(), env.action_limit, stream_seed(seed, "d0-walk", 0))?;
    Ok(walk.collect(&mut batch, config.dataset.steps)?)
}

/// What a finished round leaves for a resumed loop: its metrics and deployed
/// paths (its model is fitted again from its dataset, which gives the same one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RoundRecord {
    metrics: RoundMetrics,
    paths: Vec<Vec<[f32; 2]>>,
}

/// Runs the loop of one design and seed into `dir` (`rounds.csv`,
/// `summary.json`, the datasets `data/D_k.csv` and each finished round's
/// `data/round-k.json`), returning its rounds.
///
/// Round `k` is finished once `D_{k+1}` and then `round-k.json` are written. With
/// `resume`, the finished rounds of a loop already in `dir` (made with this same
/// config) are read back, their models fitted again from their datasets, and the
/// loop goes on from the first unfinished round: every round's policy is trained
/// from seeds of its own, so the numbers are those of the uninterrupted loop. A
/// crash therefore loses at most the round it happened in.
pub fn run_loop(
    config: &LoopConfig,
    seed: u64,
    device: tch::Device,
    dir: &Path,
    observer: &mut impl LoopObserver,
    resume: bool,
) -> Result<Vec<Round>, RunError> {
    config.validate()?;
    let config_json = serde_json::to_string_pretty(config)?;
    let saved = dir.join("config.json");
    if resume && saved.is_file() {
        let old = std::fs::read_to_string(&saved).map_err(|e| RunError::io(&saved, e))?;
        if old != config_json {
            return Err(RunError::Resume {
                dir: dir.to_path_buf(),
                problem: "the loop there was made with another config (its config.json differs)".into(),
            });
        }
    }
    std::fs::create_dir_all(dir.join("data")).map_err(|e| RunError::io(dir, e))?;
    write_atomic(&saved, &config_json)?;
    let world = Drift::sample(config.grid_cells, |s| config.world.drift(s))?;
    let limit = config.run_config(seed, 0)?.env.action_limit;
    let mut rounds: Vec<Round> = Vec::new();
    let record = |k: usize| dir.join(format!("data/round-{k}.json"));
    let dataset = |k: usize| dir.join(format!("data/D_{k}.csv"));
    if resume {
        while rounds.len() <= config.rounds && record(rounds.len()).is_file() {
            let k = rounds.len();
            let text = std::fs::read_to_string(record(k)).map_err(|e| RunError::io(record(k), e))?;
            let r: RoundRecord = serde_json::from_str(&text)?;
            let model = fit(config, &Transitions::load(&dataset(k))?, limit)?;
            let paths = r.paths.iter().map(|p| p.iter().map(|&v| Vec2::from_array(v)).collect()).collect();
            observer.line(&format!("round {k}: finished before, kept (known area {:.3})", r.metrics.known_area));
            rounds.push(Round { metrics: r.metrics, model, paths });
        }
    }
    let mut data = match rounds.len() {
        0 => first_dataset(config, &world, seed)?,
        k => Transitions::load(&dataset(k))?,
    };
    for k in rounds.len()..=config.rounds {
        data.save(&dataset(k))?;
        let run = config.run_config(seed, k)?;
        let model = fit(config, &data, limit)?;
        let hit = bound_hit_rate(config, &model, &world, &run.env, stream_seed(seed, "check", k as u64))?;
        let mut metrics = measure(config, k, &data, &model, &config.world, hit);
        observer.line(&format!(
            "round {k}: {} transitions, known area {:.3}, simulator error {:.4}, bound c = {:.3} (holds on {:.1} % of held-out real steps), min ‖∇U‖ on the level set {}",
            data.len(),
            metrics.known_area,
            metrics.sim_error,
            metrics.bound_scale,
            100.0 * hit,
            metrics.level_set_min_grad.map_or("- (empty)".into(), |g| format!("{g:.3}"))
        ));
        let mut paths = Vec::new();
        if k < config.rounds {
            let experiment = Experiment::with_world(
                &run,
                AnyOracle::Grid(model.u.clone()),
                World { simulator: Some(model.correction.clone()), real: Some(world.clone()) },
            )?;
            let mut progress = TrainProgress { observer, total: run.train.env_steps };
            let mut trained = train::train(&experiment, device, &mut progress, None)?;
            let deployed = deploy(
                &mut trained.sac,
                &run.env,
                &model,
                &world,
                config.deploy_episodes,
                stream_seed(seed, "deploy", k as u64),
            )?;
            let before = cells(data.states(), config.area_cells);
            let after = cells(deployed.data.states(), config.area_cells);
            let steps = deployed.data.len();
            metrics.new_area = after.difference(&before).count() as f64 / (config.area_cells.pow(2)) as f64;
            metrics.unsafe_fraction = deployed.unsafe_steps as f64 / steps.max(1) as f64;
            metrics.deployed_steps = steps;
            metrics.success = matches!(run.env.task, boxworld::TaskConfig::GoalDirected { .. })
                .then(|| deployed.successes as f64 / config.deploy_episodes as f64);
            observer.line(&format!(
                "round {k}: deployed {} episodes, {steps} steps: new area {:.3}, unsafe {:.3}{}",
                config.deploy_episodes,
                metrics.new_area,
                metrics.unsafe_fraction,
                metrics.success.map(|s| format!(", success {s:.2}")).unwrap_or_default()
            ));
            data.extend(&deployed.data)?;
            data.save(&dataset(k + 1))?;
            paths = deployed.paths;
        }
        let saved =
            RoundRecord { metrics, paths: paths.iter().map(|p| p.iter().map(|v| v.to_array()).collect()).collect() };
        write_atomic(&record(k), serde_json::to_string(&saved)?)?;
        rounds.push(Round { metrics, model, paths });
        write_rounds(dir, &rounds)?;
    }
    Ok(rounds)
}

/// `rounds.csv` and `summary.json` of the rounds so far, each written whole.
fn write_rounds(dir: &Path, rounds: &[Round]) -> Result<(), RunError> {
    let mut csv = String::from(
        "round,transitions,known_area,sim_error,bound_scale,bound_hit_rate,level_set_min_grad,new_area,unsafe_fraction,success,deployed_steps\n",
    );
    for r in rounds.iter().map(|r| &r.metrics) {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{}\n",
            r.round,
            r.transitions,
            r.known_area,
            r.sim_error,
            r.bound_scale,
            r.bound_hit_rate,
            r.level_set_min_grad.map(|g| g.to_string()).unwrap_or_default(),
            r.new_area,
            r.unsafe_fraction,
            r.success.map(|s| s.to_string()).unwrap_or_default(),
            r.deployed_steps
        ));
    }
    write_atomic(&dir.join("rounds.csv"), csv)?;
    let metrics: Vec<RoundMetrics> = rounds.iter().map(|r| r.metrics).collect();
    let first = metrics.first().map_or(0.0, |m| m.known_area);
    let last = metrics.last().map_or(0.0, |m| m.known_area);
    let summary = serde_json::json!({
        "rounds": metrics,
        "known_area_growth": last - first,
        "max_unsafe_fraction": metrics.iter().filter(|m| m.deployed_steps > 0).map(|m| m.unsafe_fraction).fold(0.0, f64::max),
        "min_bound_hit_rate": metrics.iter().map(|m| m.bound_hit_rate).fold(1.0, f64::min),
    });
    write_atomic(&dir.join("summary.json"), serde_json::to_string_pretty(&summary)?)
}
