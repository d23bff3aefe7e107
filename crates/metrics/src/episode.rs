//! The metrics of one episode and their means over many (`docs/design.md`, "The
//! metrics"): what training curves, evaluations, summaries and figures all report.
//!
//! An episode is the sequence of states `s_0, …, s_T` it visited (`T` transitions).
//!
//! - **Band**: `|U(s) − U_mid| ≤ ε_band`.
//! - **Unsafe** transition: `U(s') > U_mid + ε_unsafe`; the unsafe rate is their share.
//! - **Tangential speed** of a transition starting in the band:
//!   `v_t = ⟨W∇U(s)/‖∇U(s)‖, Δs⟩` (mean of `v_t` and of `|v_t|`); **normal speed**
//!   likewise with `∇U/‖∇U‖`.
//! - **Manifold coverage**: the level set `U = U_mid`, sampled at 256 points per
//!   connected component; the fraction of those within 0.03 of a visited state.
//! - **Parking index**: the share of in-band transitions with `|v_t| < 0.02`
//!   (twice the per-axis noise); undefined when the episode never enters the band.
//! - **Goal**: success, steps to the goal, and the share of steps before the goal
//!   spent in the band (the time-splitting of paper §5.3).

use glam::Vec2;
use oracle::{LevelSetGrid, Oracle, OracleError, extract_level_set};
use serde::{Deserialize, Serialize};
use shaping::SkewMatrix;

/// Thresholds and resolutions of the metrics, defaults of `docs/design.md`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsConfig {
    /// `ε_band`.
    pub band: f32,
    /// `ε_unsafe`.
    pub unsafe_margin: f32,
    /// Level-set sample points per connected component.
    pub coverage_points: usize,
    /// A sample point is covered when a visited state is this close.
    pub coverage_radius: f32,
    /// In-band transitions slower than this along the level set count as parked.
    pub parking_speed: f32,
    /// Cells per axis of the marching-squares grid over `[0, 1]²`.
    pub grid_resolution: usize,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self {
            band: 0.1,
            unsafe_margin: 0.1,
            coverage_points: 256,
            coverage_radius: 0.03,
            parking_speed: 0.02,
            grid_resolution: 512,
        }
    }
}

/// What went wrong while setting the metrics up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// The level set could not be extracted.
    #[error(transparent)]
    Oracle(#[from] OracleError),
    /// `W` is not 2×2.
    #[error("the metrics need a 2×2 `W`, got {0}×{0}")]
    Dimension(usize),
    /// The level set `U = U_mid` is empty in the unit square.
    #[error("the level set U = {0} is empty in [0, 1]²: coverage is undefined")]
    EmptyLevelSet(f32),
    /// An argument or setting had a bad value.
    #[error("invalid metrics argument `{field}`: expected {expected}, got {got}")]
    InvalidField {
        /// Name of the argument or setting.
        field: String,
        /// What a valid value looks like.
        expected: String,
        /// What was given.
        got: String,
    },
}

impl MetricsError {
    pub(crate) fn field(field: impl Into<String>, expected: impl Into<String>, got: impl std::fmt::Debug) -> Self {
        Self::InvalidField { field: field.into(), expected: expected.into(), got: format!("{got:?}") }
    }
}

/// The metrics of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// Number of transitions `T`.
    pub transitions: usize,
    /// Unsafe transitions / all transitions.
    pub unsafe_rate: f64,
    /// Transitions starting in the band.
    pub band_transitions: usize,
    /// Mean `v_t` over in-band transitions (`None` if there were none).
    pub tangential_speed: Option<f64>,
    /// Mean `|v_t|` over in-band transitions.
    pub tangential_speed_abs: Option<f64>,
    /// Mean normal speed over in-band transitions.
    pub normal_speed: Option<f64>,
    /// Mean `|normal speed|` over in-band transitions.
    pub normal_speed_abs: Option<f64>,
    /// Fraction of level-set sample points within the coverage radius of a visited state.
    pub coverage: f64,
    /// Share of in-band transitions with `|v_t| < parking_speed`.
    pub parking_index: Option<f64>,
    /// Whether the episode ended at the goal.
    pub reached_goal: bool,
    /// Steps taken to the goal, if reached.
    pub steps_to_goal: Option<usize>,
    /// Share of the steps before the goal (all steps if it was not reached) that
    /// started in the band.
    pub in_band_before_goal: f64,
}

/// Means over a set of episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    /// Number of episodes.
    pub episodes: usize,
    /// Unsafe transitions / all transitions, over all episodes.
    pub unsafe_rate: f64,
    /// Mean tangential speed over all in-band transitions.
    pub tangential_speed: Option<f64>,
    /// Mean `|v_t|` over all in-band transitions.
    pub tangential_speed_abs: Option<f64>,
    /// Mean normal speed over all in-band transitions.
    pub normal_speed_abs: Option<f64>,
    /// Mean coverage per episode.
    pub coverage: f64,
    /// Parked in-band transitions / in-band transitions, over all episodes.
    pub parking_index: Option<f64>,
    /// Share of episodes that reached the goal.
    pub success_rate: f64,
    /// Mean steps to the goal over the successful episodes.
    pub steps_to_goal: Option<f64>,
    /// Mean per-episode in-band share before the goal.
    pub in_band_before_goal: f64,
}

/// The metrics for one oracle, target level and `W`, with the level set sampled once.
/// It owns its oracle; pass a reference (`&O` is an oracle too) to borrow one.
#[derive(Debug, Clone)]
pub struct Metrics<O: Oracle> {
    oracle: O,
    u_mid: f32,
    w: SkewMatrix,
    config: MetricsConfig,
    samples: Vec<Vec2>,
}

impl<O: Oracle> Metrics<O> {
    /// Extracts and samples the level set `U = u_mid` in `[0, 1]²`.
    pub fn new(oracle: O, u_mid: f32, w: &SkewMatrix, config: MetricsConfig) -> Result<Self, MetricsError> {
        if w.dim() != 2 {
            return Err(MetricsError::Dimension(w.dim()));
        }
        let curves = extract_level_set(&oracle, u_mid, &LevelSetGrid::unit_square(config.grid_resolution))?;
        let samples: Vec<Vec2> = curves.iter().flat_map(|c| c.resample(config.coverage_points)).collect();
        if samples.is_empty() {
            return Err(MetricsError::EmptyLevelSet(u_mid));
        }
        Ok(Self { oracle, u_mid, w: w.clone(), config, samples })
    }

    /// The oracle.
    pub fn oracle(&self) -> &O {
        &self.oracle
    }

    /// The level-set sample points coverage is measured on.
    pub fn level_set_samples(&self) -> &[Vec2] {
        &self.samples
    }

    /// The tangential and normal speed of `s → s'`, and whether `s` is in the band.
    pub fn speeds(&self, s: Vec2, s_next: Vec2) -> (f32, f32, bool) {
        let (u, g) = self.oracle.value_grad_2d(s);
        let n = g.length();
        let delta = s_next - s;
        let in_band = (u - self.u_mid).abs() <= self.config.band;
        if n == 0.0 {
            return (0.0, 0.0, in_band);
        }
        (self.w.apply_2d(g).dot(delta) / n, g.dot(delta) / n, in_band)
    }

    /// Fraction of level-set samples within the coverage radius of some state.
    pub fn coverage(&self, states: &[Vec2]) -> f64 {
        let r2 = self.config.coverage_radius * self.config.coverage_radius;
        let covered = self.samples.iter().filter(|p| states.iter().any(|s| s.distance_squared(**p) <= r2)).count();
        covered as f64 / self.samples.len() as f64
    }

    /// The metrics of one episode visiting `states` (`T + 1` states), which ended at
    /// the goal if `reached_goal`.
    pub fn episode(&self, states: &[Vec2], reached_goal: bool) -> EpisodeMetrics {
        let transitions = states.len().saturating_sub(1);
        let (mut unsafe_count, mut band, mut parked) = (0usize, 0usize, 0usize);
        let (mut vt, mut vt_abs, mut vn, mut vn_abs) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
        for w in states.windows(2) {
            let (s, s_next) = (w[0], w[1]);
            unsafe_count += (self.oracle.value_grad_2d(s_next).0 > self.u_mid + self.config.unsafe_margin) as usize;
            let (t, n, in_band) = self.speeds(s, s_next);
            if in_band {
                band += 1;
                vt += f64::from(t);
                vt_abs += f64::from(t.abs());
                vn += f64::from(n);
                vn_abs += f64::from(n.abs());
                parked += (t.abs() < self.config.parking_speed) as usize;
            }
        }
        let per_band = |x: f64| (band > 0).then(|| x / band as f64);
        EpisodeMetrics {
            transitions,
            unsafe_rate: if transitions > 0 { unsafe_count as f64 / transitions as f64 } else { 0.0 },
            band_transitions: band,
            tangential_speed: per_band(vt),
            tangential_speed_abs: per_band(vt_abs),
            normal_speed: per_band(vn),
            normal_speed_abs: per_band(vn_abs),
            coverage: self.coverage(states),
            parking_index: per_band(parked as f64),
            reached_goal,
            steps_to_goal: reached_goal.then_some(transitions),
            in_band_before_goal: if transitions > 0 { band as f64 / transitions as f64 } else { 0.0 },
        }
    }
}

/// Aggregates episodes: rates over all transitions, means over episodes.
pub fn summarize(episodes: &[EpisodeMetrics]) -> Summary {
    let n = episodes.len();
    let weighted = |f: fn(&EpisodeMetrics) -> Option<f64>| per_band(episodes, |e| e.band_transitions, f);
    let mean = |f: fn(&EpisodeMetrics) -> f64| if n > 0 { episodes.iter().map(f).sum::<f64>() / n as f64 } else { 0.0 };
    let successes: Vec<usize> = episodes.iter().filter_map(|e| e.steps_to_goal).collect();
    Summary {
        episodes: n,
        unsafe_rate: per_transition(episodes, |e| e.transitions, |e| e.unsafe_rate),
        tangential_speed: weighted(|e| e.tangential_speed),
        tangential_speed_abs: weighted(|e| e.tangential_speed_abs),
        normal_speed_abs: weighted(|e| e.normal_speed_abs),
        coverage: mean(|e| e.coverage),
        parking_index: weighted(|e| e.parking_index),
        success_rate: if n > 0 { successes.len() as f64 / n as f64 } else { 0.0 },
        steps_to_goal: (!successes.is_empty()).then(|| successes.iter().sum::<usize>() as f64 / successes.len() as f64),
        in_band_before_goal: mean(|e| e.in_band_before_goal),
    }
}

/// The mean of `value` over `episodes` weighted by their transitions (`0` when
/// there are none): a rate over every step of a deployment.
pub(crate) fn per_transition<T>(episodes: &[T], transitions: impl Fn(&T) -> usize, value: impl Fn(&T) -> f64) -> f64 {
    let total: usize = episodes.iter().map(&transitions).sum();
    if total == 0 {
        return 0.0;
    }
    episodes.iter().map(|e| value(e) * transitions(e) as f64).sum::<f64>() / total as f64
}

/// The mean of `value` over `episodes` weighted by their in-band transitions
/// (`None` when none was in the band): a speed or index of the steps near the
/// level set. An episode whose value is undefined has no in-band step.
pub(crate) fn per_band<T>(
    episodes: &[T],
    band: impl Fn(&T) -> usize,
    value: impl Fn(&T) -> Option<f64>,
) -> Option<f64> {
    let total: usize = episodes.iter().map(&band).sum();
    (total > 0)
        .then(|| episodes.iter().filter_map(|e| value(e).map(|x| x * band(e) as f64)).sum::<f64>() / total as f64)
}

#[cfg(test)]
mod tests;
