//! The surface scenario: pure exploration beyond the plane, where the level set
//! `U = U_mid` of one bump is a sphere (3-D) or a 3-sphere (4-D), and a policy
//! with one fixed rotation `W` may circle a single great circle of it for ever
//! (orbit collapse). A frozen policy is deployed for a set of episodes and judged
//! on the surface ([`metrics::surface`]): what the episodes covered together, how
//! fast they moved along it, whether they parked, how much was unsafe, and in how
//! many distinct planes they orbited.
//!
//! A policy conditioned on its rotation (`"rotation": "per_episode"` in the
//! world's config: each episode draws a plane, the observation carries its `W`) is
//! deployed either cycling through a fixed set of planes ([`deployment_planes`]:
//! the coordinate planes and their diagonals) or drawing a plane per episode, as
//! in training ([`PlaneSchedule`]).

use boxworld::{Batch, Dynamics, Rotation};
use oracle::AnyOracle;
use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, RunError};
use crate::metrics::surface::{SurfaceConfig, SurfaceMetrics, SurfaceSummary};
use crate::train::Experiment;

/// Where a rotation-conditioned policy's planes come from at deployment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlaneSchedule {
    /// Episode `k` uses plane `k mod M` of [`deployment_planes`].
    Cycle,
    /// Each episode draws a uniformly random plane, as in training.
    Sample,
}

impl PlaneSchedule {
    /// Both schedules, in the order tables show them.
    pub const ALL: [Self; 2] = [Self::Cycle, Self::Sample];

    /// The schedule's name in files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cycle => "cycle",
            Self::Sample => "sample",
        }
    }
}

/// The fixed planes a deployment cycles through, flat `M × 2d` (each `u` then `v`):
/// the `d(d − 1)/2` coordinate planes `(e_i, e_j)`, `i < j`, then for each of them
/// and each other axis `k` the two diagonal planes `((e_i ± e_j)/√2, e_k)`. In 3-D
/// that is 3 + 6 = 9 planes, in 4-D 6 + 24 = 30.
pub fn deployment_planes(d: usize) -> Vec<f32> {
    let e = |i: usize| -> Vec<f32> { (0..d).map(|k| f32::from(u8::from(k == i))).collect() };
    let mut out = Vec::new();
    for i in 0..d {
        for j in i + 1..d {
            out.extend(e(i));
            out.extend(e(j));
        }
    }
    let h = std::f32::consts::FRAC_1_SQRT_2;
    for i in 0..d {
        for j in i + 1..d {
            for k in (0..d).filter(|&k| k != i && k != j) {
                for sign in [1.0, -1.0] {
                    out.extend((0..d).map(|c| {
                        if c == i {
                            h
                        } else if c == j {
                            sign * h
                        } else {
                            0.0
                        }
                    }));
                    out.extend(e(k));
                }
            }
        }
    }
    out
}

/// A frozen policy at deployment: observations `N × obs_dim` in, actions `N × d` out.
pub type Policy<'a> = dyn FnMut(&[f32]) -> Result<Vec<f32>, RunError> + 'a;

/// What a deployment visited: each episode's states, flat `(T + 1) × d`, and with a
/// rotation per episode each episode's plane `(u, v)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Deployment {
    /// The dimension `d`.
    pub dim: usize,
    /// Each episode's states.
    pub episodes: Vec<Vec<f32>>,
    /// Each episode's rotation plane, `2d` numbers (empty with a fixed rotation).
    pub planes: Vec<Vec<f32>>,
}

/// Deploys `act` for
/// `episodes` episodes of the run's world, on the simulator's dynamics, one episode
/// per environment from the stream of `seed`; a rotation-conditioned world takes
/// its planes from `schedule`.
pub fn deploy(
    experiment: &Experiment,
    episodes: usize,
    schedule: PlaneSchedule,
    seed: u64,
    act: &mut Policy<'_>,
) -> Result<Deployment, RunError> {
    let run = experiment.config();
    let env = boxworld::BoxWorldConfig { dynamics: Dynamics::Simulator, ..run.env.clone() };
    let d = env.dim;
    let per_episode = env.rotation == Rotation::PerEpisode;
    let horizon = env.horizon as usize;
    let mut batch = Batch::new(env, experiment.oracle().clone(), experiment.shaping().clone(), episodes, seed)?;
    if per_episode && schedule == PlaneSchedule::Cycle {
        batch.set_planes(Some(deployment_planes(d)))?;
        batch.reset();
    }
    let planes: Vec<Vec<f32>> = batch.planes().chunks(2 * d).map(<[f32]>::to_vec).collect();
    let mut states: Vec<Vec<f32>> = batch.positions().chunks(d).map(<[f32]>::to_vec).collect();
    let od = batch.obs_dim();
    for _ in 0..horizon {
        let actions = act(batch.obs())?;
        batch.step(&actions)?;
        for (k, s) in states.iter_mut().enumerate() {
            s.extend_from_slice(&batch.final_obs()[k * od..k * od + d]);
        }
        // Pure exploration ends every episode at the horizon, all together.
        if batch.truncated().iter().any(|&t| t) {
            break;
        }
    }
    Ok(Deployment { dim: d, episodes: states, planes })
}

/// The surface metrics of the run's level set: its oracle must be one Gaussian
/// bump, whose level set `U = U_mid` is a sphere.
pub fn surface_metrics(
    experiment: &Experiment,
    config: SurfaceConfig,
) -> Result<SurfaceMetrics<oracle::GaussianBump>, RunError> {
    let AnyOracle::Gaussian(bump) = experiment.oracle() else {
        return Err(RunError::Config(ConfigError::new(
            "oracle",
            "one Gaussian bump (the surface metrics need a level set that is a sphere)",
            "another oracle",
        )));
    };
    SurfaceMetrics::<oracle::GaussianBump>::for_bump(bump, experiment.config().u_mid(), config)
        .map_err(|e| RunError::Config(ConfigError::new("shaping.u_mid", "a level of the bump's range", e.to_string())))
}

/// Judges a deployment on the run's level surface.
pub fn judge(
    experiment: &Experiment,
    deployment: &Deployment,
    config: SurfaceConfig,
) -> Result<SurfaceSummary, RunError> {
    let m = surface_metrics(experiment, config)?;
    m.summarize(&deployment.episodes)
        .map_err(|e| RunError::Config(ConfigError::new("deployment", "states of the run's dimension", e.to_string())))
}

pub mod figure;
pub mod record;
mod run;
pub use crate::metrics::surface::{SurfaceDeployment, SurfaceRunSummary};
pub use run::{Deployed, SurfaceOptions, SurfaceOutcome, read_finished, run_surface_batch};

#[cfg(test)]
mod tests;
