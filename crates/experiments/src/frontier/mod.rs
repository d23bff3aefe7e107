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
//! 2. **Calibrate.** The smallest `c_k` with `‖d(s) − ĝ_k(s)‖ ≤ c_k·U_k(s)` at a
//!    fraction `coverage` of the held-out states: `c_k·U_k` is the bound on the
//!    simulator's error, the gap between its mean step and the real world's (`d` is
//!    the real world's drift, which the loop made and so knows; the dynamics' noise,
//!    which simulator and world share, is not part of it).
//! 3. **Train** a policy in the simulator (nominal step plus `ĝ_k`) with the design's
//!    reward on `U_k`, at the level `U_mid` (the rule: halfway between known, 0, and
//!    unknown, 1).
//! 4. **Deploy** it frozen on the real world (nominal step plus the true drift) for
//!    `deploy_episodes` episodes, and add what it visited to `D_{k+1}`.
//!
//! Each round is measured (known area, the simulator's true error, new area, unsafe
//! steps — into states where the simulator's error is over `unsafe_error` — steps
//! past the bound, the bound's hit rate over the box, task success) and written
//! before the next starts.

use std::path::Path;

use boxworld::{Batch, BoxWorldConfig, Drift, RegionWalk, TimeEmbedding, Transitions};
use glam::Vec2;
use oracle::AnyOracle;

use sac_flow::stream_seed;
use serde::{Deserialize, Serialize};
use shaping::Shaping;

use crate::error::RunError;
use crate::output::rundir::write_atomic;
use crate::train::checkpoint::{FileEntry, describe};
use crate::train::{self, Experiment, World};

mod config;
mod deploy;
mod model;
pub mod record;

pub use config::{DatasetConfig, LOOP_FILE, LoopConfig, Swirl, WorldConfig};
pub use deploy::{Deployment, deploy, unsafe_at};
use deploy::{bound_hit_rate, cells, measure};
pub use model::{Model, bound_holds, fit, model_error};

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
    /// The calibrated scale `c_k` of the bound `c_k·U_k` on the simulator's error.
    pub bound_scale: f32,
    /// Fraction of a grid of states over the whole box where the bound holds.
    pub bound_hit_rate: f64,
    /// Assumption 1 on the learned `U_k`: the smallest `‖∇U_k‖` on the level set
    /// `U_k = U_mid` (none if the level set is empty). Positive: `U_mid` is a
    /// regular value, and the level set a union of smooth curves.
    pub level_set_min_grad: Option<f32>,
    /// Fraction of the area grid's cells the round's deployment visited and `D_k`
    /// had not (none in the last round, which is not deployed).
    pub new_area: f64,
    /// Fraction of the deployed steps into a state where the simulator's error
    /// `‖d(s) − ĝ_k(s)‖` is over the tolerance `unsafe_error`.
    pub unsafe_fraction: f64,
    /// Fraction of the deployed steps into a state where the simulator's error is
    /// over the bound `c_k·U_k(s)`: where the model was wrong by more than it claimed.
    pub bound_miss_fraction: f64,
    /// Fraction of deployed episodes that reached the goal (goal-directed only).
    pub success: Option<f64>,
    /// Deployed steps.
    pub deployed_steps: usize,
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
    /// Checked between the steps of a round's training, deployment and between
    /// rounds: `true` gives the round in progress up ([`RunError::LoopStopped`]).
    fn stop(&self) -> bool {
        false
    }
}

struct TrainProgress<'a, O: LoopObserver> {
    observer: &'a mut O,
    total: usize,
}

impl<O: LoopObserver> train::Observer for TrainProgress<'_, O> {
    fn step(&mut self, env_steps: usize, _updates: u64) {
        self.observer.train_step(env_steps, self.total);
    }

    fn stop(&self) -> bool {
        self.observer.stop()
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
    batch.set_drift(Some(world.clone()))?;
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
    /// The size and hash of the datasets the round read and wrote (`D_k.csv`,
    /// and `D_{k+1}.csv` but for the last round), checked when a resumed loop reads
    /// them back (absent in records of older loops).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    datasets: std::collections::BTreeMap<String, FileEntry>,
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
    if resume {
        same_config(dir, config)?;
    }
    std::fs::create_dir_all(dir.join("data")).map_err(|e| RunError::io(dir, e))?;
    write_atomic(&saved, &config_json)?;
    let world = Drift::sample(config.grid_cells, |s| config.world.drift(s))?;
    // Every round trains a policy of the same size: round 0's must fit in memory.
    crate::train::memory::check(&[&config.run_config(seed, 0)?])?;
    let limit = config.run_config(seed, 0)?.env.action_limit;
    let mut rounds: Vec<Round> = Vec::new();
    let record = |k: usize| dir.join(format!("data/round-{k}.json"));
    let dataset = |k: usize| dir.join(format!("data/D_{k}.csv"));
    if resume {
        while rounds.len() <= config.rounds && record(rounds.len()).is_file() {
            let k = rounds.len();
            let text = std::fs::read_to_string(record(k)).map_err(|e| RunError::io(record(k), e))?;
            let broken = |problem: String| RunError::Resume { dir: dir.to_path_buf(), problem };
            let r: RoundRecord = metrics::files::parse_json(&text)
                .and_then(serde_json::from_value)
                .map_err(|e| broken(format!("{} is not a finished round's record ({e})", record(k).display())))?;
            // The datasets are what the rounds are fitted on again: each must be
            // the file the round wrote.
            let record_name = format!("data/round-{k}.json");
            for (name, entry) in &r.datasets {
                if let Some(problem) = entry.differs(&dir.join("data").join(name), name, &record_name)? {
                    return Err(broken(problem));
                }
            }
            let model = fit(config, &Transitions::load(&dataset(k))?, limit)?;
            let paths = r.paths.iter().map(|p| p.iter().map(|&v| Vec2::from_array(v)).collect()).collect();
            observer.line(&format!("round {k}: finished before, kept (known area {:.3})", r.metrics.known_area));
            rounds.push(Round { metrics: r.metrics, model, paths });
        }
    }
    if rounds.len() > config.rounds {
        // Every round had finished: the loop is read back, not continued (its
        // last round deploys nothing, so there is no dataset after it).
        write_rounds(dir, &rounds)?;
        return Ok(rounds);
    }
    let mut data = match rounds.len() {
        0 => first_dataset(config, &world, seed)?,
        k => Transitions::load(&dataset(k))?,
    };
    let stopped = |round: usize| RunError::LoopStopped { dir: dir.to_path_buf(), round };
    for k in rounds.len()..=config.rounds {
        if observer.stop() {
            return Err(stopped(k));
        }
        data.save(&dataset(k))?;
        let run = config.run_config(seed, k)?;
        let model = fit(config, &data, limit)?;
        let hit = bound_hit_rate(config, &model);
        let mut metrics = measure(config, k, &data, &model, &config.world, hit);
        observer.line(&format!(
            "round {k}: {} transitions, known area {:.3}, simulator error {:.4}, bound c = {:.3} (holds at {:.1} % of the box), min ‖∇U‖ on the level set {}",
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
            if trained.stopped {
                return Err(stopped(k));
            }
            let Some(deployed) = deploy(
                &mut trained.sac,
                &run.env,
                config,
                &model,
                &world,
                stream_seed(seed, "deploy", k as u64),
                &|| observer.stop(),
            )?
            else {
                return Err(stopped(k));
            };
            let before = cells(data.states(), config.area_cells);
            let after = cells(deployed.data.states(), config.area_cells);
            let steps = deployed.data.len();
            metrics.new_area = after.difference(&before).count() as f64 / (config.area_cells.pow(2)) as f64;
            metrics.unsafe_fraction = deployed.unsafe_steps as f64 / steps.max(1) as f64;
            metrics.bound_miss_fraction = deployed.bound_misses as f64 / steps.max(1) as f64;
            metrics.deployed_steps = steps;
            metrics.success = matches!(run.env.task, boxworld::TaskConfig::GoalDirected { .. })
                .then(|| deployed.successes as f64 / config.deploy_episodes as f64);
            observer.line(&format!(
                "round {k}: deployed {} episodes, {steps} steps: new area {:.3}, unsafe {:.3}, past the bound {:.3}{}",
                config.deploy_episodes,
                metrics.new_area,
                metrics.unsafe_fraction,
                metrics.bound_miss_fraction,
                metrics.success.map(|s| format!(", success {s:.2}")).unwrap_or_default()
            ));
            data.extend(&deployed.data)?;
            data.save(&dataset(k + 1))?;
            paths = deployed.paths;
        }
        let mut datasets = std::collections::BTreeMap::new();
        for j in [k, k + 1].into_iter().filter(|&j| dataset(j).is_file() && j <= config.rounds) {
            let name = format!("D_{j}.csv");
            datasets.insert(name, describe(&dataset(j)).map_err(|e| RunError::io(dataset(j), e))?);
        }
        let saved = RoundRecord {
            metrics,
            paths: paths.iter().map(|p| p.iter().map(|v| v.to_array()).collect()).collect(),
            datasets,
        };
        write_atomic(&record(k), serde_json::to_string(&saved)?)?;
        rounds.push(Round { metrics, model, paths });
        write_rounds(dir, &rounds)?;
    }
    Ok(rounds)
}

/// Checks that the loop in `dir`, where it has written its config, was made with
/// `config`, as `--resume` needs of every loop it continues or keeps, finished or
/// not: the differing fields are named.
pub fn same_config(dir: &Path, config: &LoopConfig) -> Result<(), RunError> {
    let saved = dir.join("config.json");
    if !saved.is_file() {
        return Ok(());
    }
    let refuse = |problem: String| RunError::Resume { dir: dir.to_path_buf(), problem };
    let text = std::fs::read_to_string(&saved).map_err(|e| RunError::io(&saved, e))?;
    let differences = crate::run::saved_config_differences(&text, config)?.map_err(refuse)?;
    if !differences.is_empty() {
        return Err(refuse(format!(
            "the loop there was made with another config; a resumed loop must be the same loop. Differences:\n  {}",
            differences.join("\n  ")
        )));
    }
    Ok(())
}

/// `rounds.csv` and `summary.json` of the rounds so far, each written whole.
fn write_rounds(dir: &Path, rounds: &[Round]) -> Result<(), RunError> {
    let mut csv = String::from(
        "round,transitions,known_area,sim_error,bound_scale,bound_hit_rate,level_set_min_grad,new_area,unsafe_fraction,bound_miss_fraction,success,deployed_steps\n",
    );
    for r in rounds.iter().map(|r| &r.metrics) {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.round,
            r.transitions,
            r.known_area,
            r.sim_error,
            r.bound_scale,
            r.bound_hit_rate,
            r.level_set_min_grad.map(|g| g.to_string()).unwrap_or_default(),
            r.new_area,
            r.unsafe_fraction,
            r.bound_miss_fraction,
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
        "max_bound_miss_fraction": metrics.iter().filter(|m| m.deployed_steps > 0).map(|m| m.bound_miss_fraction).fold(0.0, f64::max),
        "min_bound_hit_rate": metrics.iter().map(|m| m.bound_hit_rate).fold(1.0, f64::min),
    });
    Ok(write_atomic(&dir.join("summary.json"), serde_json::to_string_pretty(&summary)?)?)
}
