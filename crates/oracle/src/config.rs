//! Serde configurations of the analytic oracles and the enum they build.

use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::{BumpSum, CurvatureBounds, GaussianBump, GridOracle, Oracle, OracleError};

fn one() -> f32 {
    1.0
}

/// One Gaussian bump: center, width `σ`, amplitude `A` (default 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BumpConfig {
    /// Center `c`, one coordinate per state dimension.
    pub center: Vec<f32>,
    /// Width `σ > 0`.
    pub sigma: f32,
    /// Amplitude `A > 0`.
    #[serde(default = "one")]
    pub amplitude: f32,
}

impl BumpConfig {
    fn build(&self, prefix: &str) -> Result<GaussianBump, OracleError> {
        GaussianBump::validated(prefix, self.center.clone(), self.sigma, self.amplitude)
    }
}

/// Which oracle to build, tagged by `kind`.
///
/// ```json
/// {"kind": "gaussian", "center": [0.5, 0.5], "sigma": 0.12}
/// {"kind": "sum_of_bumps", "bumps": [{"center": [0.5, 0.5], "sigma": 0.08}, …]}
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum OracleConfig {
    /// A single Gaussian bump.
    Gaussian {
        /// Center `c`.
        center: Vec<f32>,
        /// Width `σ > 0`.
        sigma: f32,
        /// Amplitude `A > 0`.
        #[serde(default = "one")]
        amplitude: f32,
    },
    /// A sum of Gaussian bumps.
    SumOfBumps {
        /// The bumps, all of the same dimension.
        bumps: Vec<BumpConfig>,
    },
}

impl OracleConfig {
    /// Pure exploration (`docs/design.md`): one region at (0.5, 0.5), σ = 0.12, A = 1.
    pub fn pure_exploration() -> Self {
        Self::Gaussian { center: vec![0.5, 0.5], sigma: 0.12, amplitude: 1.0 }
    }

    /// Goal-directed (`docs/design.md`): regions at (0.5, 0.5), (0.2, 0.8), (0.8, 0.2), each σ = 0.08.
    pub fn goal_directed() -> Self {
        let bump = |x: f32, y: f32| BumpConfig { center: vec![x, y], sigma: 0.08, amplitude: 1.0 };
        Self::SumOfBumps { bumps: vec![bump(0.5, 0.5), bump(0.2, 0.8), bump(0.8, 0.2)] }
    }

    /// Validates the configuration and builds the oracle.
    pub fn build(&self) -> Result<AnyOracle, OracleError> {
        Ok(match self {
            Self::Gaussian { center, sigma, amplitude } => {
                AnyOracle::Gaussian(GaussianBump::validated("", center.clone(), *sigma, *amplitude)?)
            }
            Self::SumOfBumps { bumps } => {
                let built = bumps
                    .iter()
                    .enumerate()
                    .map(|(i, b)| b.build(&format!("bumps[{i}].")))
                    .collect::<Result<Vec<_>, _>>()?;
                AnyOracle::SumOfBumps(BumpSum::new(built)?)
            }
        })
    }
}

impl Default for OracleConfig {
    fn default() -> Self {
        Self::pure_exploration()
    }
}

/// An oracle built from an [`OracleConfig`], or a tabulated one (a learned `U`
/// sampled on a grid); dispatches statically to its variant.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyOracle {
    /// A single bump.
    Gaussian(GaussianBump),
    /// A sum of bumps.
    SumOfBumps(BumpSum),
    /// A 2-D table read by bicubic interpolation (for example a
    /// [`crate::GpOracle`] sampled once with [`GridOracle::sample`]).
    Grid(GridOracle),
}

macro_rules! dispatch {
    ($self:ident, $o:ident => $e:expr) => {
        match $self {
            AnyOracle::Gaussian($o) => $e,
            AnyOracle::SumOfBumps($o) => $e,
            AnyOracle::Grid($o) => $e,
        }
    };
}

impl Oracle for AnyOracle {
    fn dim(&self) -> usize {
        dispatch!(self, o => o.dim())
    }
    fn value(&self, s: &[f32]) -> f32 {
        dispatch!(self, o => o.value(s))
    }
    fn value_grad(&self, s: &[f32], grad: &mut [f32]) -> f32 {
        dispatch!(self, o => o.value_grad(s, grad))
    }
    fn hessian(&self, s: &[f32], hess: &mut [f32]) -> bool {
        dispatch!(self, o => o.hessian(s, hess))
    }
    #[inline]
    fn value_grad_2d(&self, s: Vec2) -> (f32, Vec2) {
        dispatch!(self, o => o.value_grad_2d(s))
    }
    // Inlined into the box world's step, so that each of its SIMD kernels compiles
    // the oracle's loop for its own target.
    #[inline(always)]
    fn value_grad_2d_chunk(&self, states: &[f32], u: &mut [f32], gx: &mut [f32], gy: &mut [f32]) {
        dispatch!(self, o => o.value_grad_2d_chunk(states, u, gx, gy))
    }
    fn value_2d_chunk(&self, states: &[f32], u: &mut [f32]) {
        dispatch!(self, o => o.value_2d_chunk(states, u))
    }
    fn scale(&self) -> f32 {
        dispatch!(self, o => o.scale())
    }
    fn curvature_bounds(&self) -> Option<CurvatureBounds> {
        dispatch!(self, o => o.curvature_bounds())
    }
    // Dispatch once per batch, not once per state.
    fn value_batch(&self, states: &[f32], values: &mut [f32]) -> Result<(), OracleError> {
        dispatch!(self, o => o.value_batch(states, values))
    }
    fn value_grad_batch(&self, states: &[f32], values: &mut [f32], grads: &mut [f32]) -> Result<(), OracleError> {
        dispatch!(self, o => o.value_grad_batch(states, values, grads))
    }
}
