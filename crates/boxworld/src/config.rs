//! The box world's configuration (`docs/design.md`), every field with its default.

use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::BoxWorldError;

/// Which dynamics a batch runs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dynamics {
    /// `s' = clip(s + a + n)`, `n ~ N(0, σ²I)`: the simulator the policy trains in.
    #[default]
    Simulator,
    /// The simulator plus `κ·(U(s)/A_max)·ξ`, `ξ ~ N(0, I)`: the "real" world of
    /// deployment, unreliable exactly where the oracle says so.
    Real,
}

/// Where the rotation `W` of the vector-field reward comes from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rotation {
    /// The reward's own `W`, the same in every episode.
    #[default]
    Fixed,
    /// Each episode draws a rotation plane, spanned by an orthonormal pair `(u, v)`
    /// uniformly distributed over the planes through the origin, and the reward uses
    /// `W = u vᵀ − v uᵀ` in place of its own `W`; the observation carries the
    /// `d(d − 1)/2` entries `W[i][j]`, `i < j`, so that a policy can be conditioned
    /// on its rotation (`π(a | s, W)`). [`crate::Batch::set_planes`] fixes the planes
    /// instead, for a deployment that cycles through a chosen set.
    PerEpisode,
}

impl Rotation {
    fn is_fixed(&self) -> bool {
        *self == Self::Fixed
    }
}

/// The task: what the base reward is and whether the goal ends an episode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TaskConfig {
    /// No base reward; only the horizon ends an episode.
    #[default]
    PureExploration,
    /// Reach the goal disc: base reward `progress·(‖s − g‖ − ‖s' − g‖) − step_penalty`,
    /// plus `bonus` and termination on entering the disc.
    GoalDirected {
        /// Center `g` of the goal disc.
        #[serde(default = "goal_center")]
        center: [f32; 2],
        /// Radius of the goal disc.
        #[serde(default = "goal_radius")]
        radius: f32,
        /// Scale of the distance-progress reward.
        #[serde(default = "progress")]
        progress: f32,
        /// Cost of every step.
        #[serde(default = "step_penalty")]
        step_penalty: f32,
        /// Bonus for reaching the goal.
        #[serde(default = "bonus")]
        bonus: f32,
    },
}

fn goal_center() -> [f32; 2] {
    [0.9, 0.9]
}
fn goal_radius() -> f32 {
    0.05
}
fn progress() -> f32 {
    10.0
}
fn step_penalty() -> f32 {
    0.01
}
fn bonus() -> f32 {
    20.0
}

impl TaskConfig {
    /// The goal-directed task with the defaults of `docs/design.md`: goal (0.9, 0.9), radius 0.05,
    /// progress ×10, step penalty 0.01, bonus +20.
    pub fn goal_directed() -> Self {
        Self::GoalDirected {
            center: goal_center(),
            radius: goal_radius(),
            progress: progress(),
            step_penalty: step_penalty(),
            bonus: bonus(),
        }
    }

    /// Base reward of `s → s'` and whether `s'` ends the episode (reached the goal).
    #[inline(always)]
    pub fn base_reward(&self, s: Vec2, s_next: Vec2) -> (f32, bool) {
        match *self {
            Self::PureExploration => (0.0, false),
            Self::GoalDirected { center, radius, progress, step_penalty, bonus } => {
                let g = Vec2::from_array(center);
                let d_next = s_next.distance(g);
                let reached = d_next <= radius;
                let r = progress * (s.distance(g) - d_next) - step_penalty;
                (if reached { r + bonus } else { r }, reached)
            }
        }
    }
}

/// The time feature appended to the observation, of `τ = t/H`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeEmbedding {
    /// Observation `[x, y]`.
    #[default]
    None,
    /// Observation `[x, y, τ]`.
    Linear,
    /// Observation `[x, y, τ, sin 2πτ, cos 2πτ, …, sin 2πkτ, cos 2πkτ]`.
    Fourier(u32),
}

impl TimeEmbedding {
    /// Number of features it appends.
    pub fn len(&self) -> usize {
        match self {
            Self::None => 0,
            Self::Linear => 1,
            Self::Fourier(k) => 1 + 2 * *k as usize,
        }
    }

    /// Whether it appends nothing.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes the features of `τ` into `out` (length [`TimeEmbedding::len`]).
    #[inline]
    pub fn write(&self, tau: f32, out: &mut [f32]) {
        match self {
            Self::None => {}
            Self::Linear => out[0] = tau,
            Self::Fourier(k) => {
                out[0] = tau;
                for i in 1..=*k as usize {
                    let (sin, cos) = (std::f32::consts::TAU * i as f32 * tau).sin_cos();
                    (out[2 * i - 1], out[2 * i]) = (sin, cos);
                }
            }
        }
    }
}

/// Whether the learner bootstraps through the horizon (Pardo et al. 2018).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "BootstrapRepr", into = "BootstrapRepr")]
pub enum BootstrapAtHorizon {
    /// Bootstrap exactly when the observation has no time embedding.
    #[default]
    Auto,
    /// Always bootstrap: the horizon is a truncation.
    Always,
    /// Never bootstrap: the horizon is a true end of the episode.
    Never,
}

/// JSON form of [`BootstrapAtHorizon`]: `"auto"`, `true` or `false`.
#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum BootstrapRepr {
    Bool(bool),
    Word(String),
}

impl TryFrom<BootstrapRepr> for BootstrapAtHorizon {
    type Error = String;
    fn try_from(r: BootstrapRepr) -> Result<Self, String> {
        match r {
            BootstrapRepr::Bool(true) => Ok(Self::Always),
            BootstrapRepr::Bool(false) => Ok(Self::Never),
            BootstrapRepr::Word(w) if w == "auto" => Ok(Self::Auto),
            BootstrapRepr::Word(w) => Err(format!("bootstrap_at_horizon must be \"auto\", true or false, got \"{w}\"")),
        }
    }
}

impl From<BootstrapAtHorizon> for BootstrapRepr {
    fn from(b: BootstrapAtHorizon) -> Self {
        match b {
            BootstrapAtHorizon::Auto => Self::Word("auto".into()),
            BootstrapAtHorizon::Always => Self::Bool(true),
            BootstrapAtHorizon::Never => Self::Bool(false),
        }
    }
}

/// Thresholds of the per-episode statistics (defaults in `docs/design.md`, "The metrics").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonitorConfig {
    /// The target level `U_mid`.
    #[serde(default = "u_mid")]
    pub u_mid: f32,
    /// A state is in the band when `|U(s) − U_mid| ≤ band`.
    #[serde(default = "tenth")]
    pub band: f32,
    /// A transition is unsafe when `U(s') > U_mid + unsafe_margin`.
    #[serde(default = "tenth")]
    pub unsafe_margin: f32,
}

fn u_mid() -> f32 {
    0.5
}
fn tenth() -> f32 {
    0.1
}

impl Default for MonitorConfig {
    fn default() -> Self {
        Self { u_mid: 0.5, band: 0.1, unsafe_margin: 0.1 }
    }
}

/// The longest episode a config may ask for: over a thousand times the paper's 60
/// steps, so that a typo is an error naming the field rather than an evaluation
/// that fills the memory (each evaluation keeps every step of every episode).
pub const MAX_HORIZON: u32 = 1 << 16;

/// The largest state dimension a config may ask for (a rotation-conditioned
/// observation grows with `d²`).
pub const MAX_DIM: usize = 8;

fn is_planar(d: &usize) -> bool {
    *d == 2
}

/// The box world of the paper's appendix with the numbers of `docs/design.md`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxWorldConfig {
    /// Dimension `d` of the state `[0, 1]^d` and the action `[−limit, limit]^d`
    /// (2 to [`MAX_DIM`]; the goal-directed task and a drift are 2-D only).
    #[serde(skip_serializing_if = "is_planar")]
    pub dim: usize,
    /// Pure exploration or goal-directed.
    pub task: TaskConfig,
    /// Episode length `H` (steps, at most [`MAX_HORIZON`]); reaching it is
    /// reported as `truncated`.
    pub horizon: u32,
    /// Lower corner of the start region (`d` coordinates).
    pub start_lo: Vec<f32>,
    /// Upper corner of the start region (`d` coordinates).
    pub start_hi: Vec<f32>,
    /// Actions are clipped to `[−limit, limit]^d`.
    pub action_limit: f32,
    /// Standard deviation of the simulator's noise per axis.
    pub noise_std: f32,
    /// `κ` of the real dynamics' extra noise `κ·(U(s)/A_max)·ξ`.
    pub real_noise_kappa: f32,
    /// Simulator or real dynamics.
    pub dynamics: Dynamics,
    /// Time feature of the observation.
    pub time_embedding: TimeEmbedding,
    /// Whether the learner bootstraps at the horizon (`"auto"`, `true`, `false`).
    pub bootstrap_at_horizon: BootstrapAtHorizon,
    /// Thresholds of the episode statistics.
    pub monitor: MonitorConfig,
    /// The reward's rotation: fixed, or a plane drawn each episode.
    #[serde(skip_serializing_if = "Rotation::is_fixed")]
    pub rotation: Rotation,
}

impl Default for BoxWorldConfig {
    fn default() -> Self {
        Self {
            dim: 2,
            task: TaskConfig::PureExploration,
            horizon: 60,
            start_lo: vec![0.05, 0.05],
            start_hi: vec![0.2, 0.2],
            action_limit: 0.1,
            noise_std: 0.01,
            real_noise_kappa: 0.05,
            dynamics: Dynamics::Simulator,
            time_embedding: TimeEmbedding::None,
            bootstrap_at_horizon: BootstrapAtHorizon::Auto,
            monitor: MonitorConfig::default(),
            rotation: Rotation::Fixed,
        }
    }
}

fn finite_at_least(field: &str, x: f32, min: f32, strict: bool) -> Result<(), BoxWorldError> {
    let ok = x.is_finite() && if strict { x > min } else { x >= min };
    if ok {
        Ok(())
    } else {
        Err(BoxWorldError::field(field, format!("a finite number {} {min}", if strict { ">" } else { ">=" }), x))
    }
}

impl BoxWorldConfig {
    /// Length of one observation: the state's `d`, the time embedding, and with a
    /// rotation per episode the `d(d − 1)/2` entries of its `W`.
    pub fn obs_dim(&self) -> usize {
        self.dim + self.time_embedding.len() + self.rotation_obs_len()
    }

    /// How many entries of the episode's `W` the observation carries (0 unless the
    /// rotation is drawn per episode).
    pub fn rotation_obs_len(&self) -> usize {
        match self.rotation {
            Rotation::Fixed => 0,
            Rotation::PerEpisode => self.dim * (self.dim - 1) / 2,
        }
    }

    /// Whether a learner should bootstrap through the horizon, `auto` resolved.
    pub fn bootstraps_at_horizon(&self) -> bool {
        match self.bootstrap_at_horizon {
            BootstrapAtHorizon::Auto => self.time_embedding.is_empty(),
            BootstrapAtHorizon::Always => true,
            BootstrapAtHorizon::Never => false,
        }
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), BoxWorldError> {
        if !(1..=MAX_HORIZON).contains(&self.horizon) {
            return Err(BoxWorldError::field(
                "horizon",
                format!("at least 1 and at most {MAX_HORIZON} steps"),
                self.horizon,
            ));
        }
        if !(2..=MAX_DIM).contains(&self.dim) {
            return Err(BoxWorldError::field("dim", format!("a dimension from 2 to {MAX_DIM}"), self.dim));
        }
        for (name, corner) in [("start_lo", &self.start_lo), ("start_hi", &self.start_hi)] {
            if corner.len() != self.dim {
                return Err(BoxWorldError::field(
                    name,
                    format!("{} coordinates, one per dimension (dim = {})", self.dim, self.dim),
                    corner.len(),
                ));
            }
        }
        if self.dim != 2 && self.task != TaskConfig::PureExploration {
            return Err(BoxWorldError::field(
                "task",
                format!("pure_exploration: the goal-directed task is 2-dimensional, and dim = {}", self.dim),
                "goal_directed",
            ));
        }
        for axis in 0..self.dim {
            let (lo, hi) = (self.start_lo[axis], self.start_hi[axis]);
            if !(lo.is_finite() && (0.0..=1.0).contains(&lo)) {
                return Err(BoxWorldError::field(format!("start_lo[{axis}]"), "a number in [0, 1]", lo));
            }
            if !(hi.is_finite() && hi <= 1.0 && hi >= lo) {
                return Err(BoxWorldError::field(
                    format!("start_hi[{axis}]"),
                    format!("a number in [start_lo[{axis}] = {lo}, 1]"),
                    hi,
                ));
            }
        }
        finite_at_least("action_limit", self.action_limit, 0.0, true)?;
        finite_at_least("noise_std", self.noise_std, 0.0, false)?;
        finite_at_least("real_noise_kappa", self.real_noise_kappa, 0.0, false)?;
        if let TimeEmbedding::Fourier(0) = self.time_embedding {
            return Err(BoxWorldError::field("time_embedding.fourier", "at least 1 frequency", 0));
        }
        if let TaskConfig::GoalDirected { center, radius, progress, step_penalty, bonus } = self.task {
            if let Some(c) = center.iter().find(|c| !(c.is_finite() && (0.0..=1.0).contains(*c))) {
                return Err(BoxWorldError::field("task.center", "coordinates in [0, 1]", c));
            }
            finite_at_least("task.radius", radius, 0.0, true)?;
            for (name, x) in [("task.progress", progress), ("task.step_penalty", step_penalty), ("task.bonus", bonus)] {
                if !x.is_finite() {
                    return Err(BoxWorldError::field(name, "a finite number", x));
                }
            }
        }
        if !self.monitor.u_mid.is_finite() {
            return Err(BoxWorldError::field("monitor.u_mid", "a finite number", self.monitor.u_mid));
        }
        finite_at_least("monitor.band", self.monitor.band, 0.0, false)?;
        finite_at_least("monitor.unsafe_margin", self.monitor.unsafe_margin, 0.0, false)?;
        Ok(())
    }
}
