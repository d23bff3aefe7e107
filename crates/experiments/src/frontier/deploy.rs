//! Step 4 of a round and what it measures: the frozen policy on the real world,
//! its unsafe steps, the bound's hit rate and the round's metrics.

use std::collections::HashSet;

use boxworld::{Batch, BoxWorldConfig, Drift, Dynamics, Transitions};
use glam::Vec2;
use oracle::{AnyOracle, Oracle};
use sac_flow::Sac;
use shaping::Shaping;

use super::model::{Model, bound_holds, model_error};
use super::{LoopConfig, RoundMetrics, WorldConfig};
use crate::error::RunError;

/// The cells of an `m × m` grid over the box that `states` (flat `[x, y, …]`) visit.
pub(super) fn cells(states: &[f32], m: usize) -> HashSet<(usize, usize)> {
    let cell = |x: f32| ((x * m as f32) as usize).min(m - 1);
    states.chunks_exact(2).map(|p| (cell(p[0]), cell(p[1]))).collect()
}

/// The centre of cell `k` (row-major, `x` fastest) of an `m × m` grid over the box.
pub(super) fn cell_centre(k: usize, m: usize) -> Vec2 {
    Vec2::new(((k % m) as f32 + 0.5) / m as f32, ((k / m) as f32 + 0.5) / m as f32)
}

/// What a deployment collected.
pub struct Deployment {
    /// The transitions of every episode up to its end.
    pub data: Transitions,
    /// Steps into a state where the simulator's error is over the loop's tolerance
    /// `unsafe_error`.
    pub unsafe_steps: usize,
    /// Steps into a state where the simulator's error is over the bound `c_k·U_k`.
    pub bound_misses: usize,
    /// Episodes that reached the goal.
    pub successes: usize,
    /// Each episode's visited states.
    pub paths: Vec<Vec<Vec2>>,
}

/// Whether a step into `s` is unsafe: the simulator's error there, `‖d(s) − ĝ_k(s)‖`,
/// is over the tolerance `unsafe_error` (the same whatever the oracle says).
pub fn unsafe_at(config: &LoopConfig, model: &Model, s: Vec2) -> bool {
    model_error(model, &config.world, s) > config.unsafe_error
}

/// Runs `config.deploy_episodes` episodes of the frozen policy `sac` on the real
/// world `world` (the tabulated `config.world`) from the deployment's random
/// stream, one episode per environment; `None` when `stop` (asked before every
/// step) gave it up.
pub fn deploy(
    sac: &mut Sac,
    env: &BoxWorldConfig,
    config: &LoopConfig,
    model: &Model,
    world: &Drift,
    seed: u64,
    stop: &dyn Fn() -> bool,
) -> Result<Option<Deployment>, RunError> {
    let env = BoxWorldConfig { dynamics: Dynamics::Simulator, ..env.clone() };
    let episodes = config.deploy_episodes;
    let mut batch = Batch::new(env.clone(), AnyOracle::Grid(model.u.clone()), Shaping::None, episodes, seed)?;
    batch.set_drift(Some(world.clone()))?;
    let mut data = Transitions::new(2);
    let (mut unsafe_steps, mut bound_misses, mut successes) = (0, 0, 0);
    let mut paths: Vec<Vec<Vec2>> = batch.positions().chunks(2).map(|p| vec![Vec2::new(p[0], p[1])]).collect();
    let mut ended = vec![false; episodes];
    let mut obs = batch.obs().to_vec();
    for _ in 0..env.horizon {
        if stop() {
            return Ok(None);
        }
        let before = batch.positions().to_vec();
        let actions = sac_flow::guarded("acting", || sac.act(&obs, true))?;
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
            unsafe_steps += unsafe_at(config, model, sn) as usize;
            bound_misses += !bound_holds(model, &config.world, sn) as usize;
            if batch.terminated()[k] {
                successes += 1;
            }
            ended[k] = batch.terminated()[k] || batch.truncated()[k];
        }
        obs.copy_from_slice(batch.obs());
    }
    Ok(Some(Deployment { data, unsafe_steps, bound_misses, successes, paths }))
}

/// Fraction of the states of a `check_per_axis²` grid of cell centres over the box
/// where the bound holds: it is checked where the data are and where they are not.
pub(super) fn bound_hit_rate(config: &LoopConfig, model: &Model) -> f64 {
    let m = config.check_per_axis;
    let held = (0..m * m).filter(|&k| bound_holds(model, &config.world, cell_centre(k, m))).count();
    held as f64 / (m * m) as f64
}

/// The round's fit metrics (everything but what a deployment adds).
pub(super) fn measure(
    config: &LoopConfig,
    round: usize,
    data: &Transitions,
    model: &Model,
    world: &WorldConfig,
    hit: f64,
) -> RoundMetrics {
    let m = config.area_cells;
    let centers = (0..m * m).map(|k| cell_centre(k, m));
    let (mut known, mut error) = (0usize, 0.0_f64);
    for s in centers {
        known += (model.u.value(&s.to_array()) < config.u_mid) as usize;
        error += f64::from(model_error(model, world, s));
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
        bound_miss_fraction: 0.0,
        success: None,
        deployed_steps: 0,
    }
}
