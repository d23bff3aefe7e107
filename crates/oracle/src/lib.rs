#![doc = include_str!("../README.md")]

mod config;
pub mod elementary;
mod error;
mod gaussian;
mod gp;
mod grid;
mod level_set;
mod regularity;
#[cfg(feature = "proptest")]
pub mod strategies;

pub use config::{AnyOracle, BumpConfig, OracleConfig};
pub use error::{OracleError, check_len};
pub use gaussian::{BumpSum, GaussianBump};
pub use gp::{GpConfig, GpOracle, MAX_DIM, MAX_INDUCING, calibrate};
pub use grid::GridOracle;
pub use level_set::{LevelSetGrid, Polyline, extract_level_set};
pub use regularity::{RegularityReport, check_regularity, check_regularity_sampled};

use glam::Vec2;
use rayon::prelude::*;

/// Number of states one rayon task evaluates in the batched calls: large enough to
/// amortise scheduling, small enough to balance two to many cores.
pub const BATCH_CHUNK: usize = 2048;

/// Global bounds on the derivatives of `U`, used for the constant `L_Ψ` of Theorem 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvatureBounds {
    /// `G ≥ sup_s ‖∇U(s)‖`.
    pub grad_sup: f32,
    /// `H ≥ sup_s ‖∇²U(s)‖_op`.
    pub hessian_sup: f32,
}

impl CurvatureBounds {
    /// Bound on the curvature of `Ψ = log cosh(U − U_mid)` (Theorem 1, claim 1).
    ///
    /// `∇²Ψ = sech²(φ)·∇U∇Uᵀ + tanh(φ)·∇²U` with `φ = U − U_mid`, and
    /// `sech² ≤ 1`, `|tanh| ≤ 1`, so `‖∇²Ψ‖_op ≤ G² + H` for every `U_mid`.
    pub fn psi_curvature(&self) -> f32 {
        self.grad_sup * self.grad_sup + self.hessian_sup
    }
}

/// An uncertainty oracle `U: ℝ^d → ℝ`.
///
/// Implementations must not allocate per query. The scalar methods take a state of
/// length [`Oracle::dim`]; passing another length is a logic error (checked in debug
/// builds). The batched methods check every length and return an error instead.
pub trait Oracle: Send + Sync {
    /// Dimension `d` of the state space.
    fn dim(&self) -> usize;

    /// `U(s)`.
    fn value(&self, s: &[f32]) -> f32;

    /// `U(s)`, with `∇U(s)` written into `grad` (length `d`).
    fn value_grad(&self, s: &[f32], grad: &mut [f32]) -> f32;

    /// Writes the Hessian `∇²U(s)` (row-major `d × d`) into `hess` and returns `true`,
    /// or returns `false` when this oracle has no cheap Hessian.
    fn hessian(&self, _s: &[f32], _hess: &mut [f32]) -> bool {
        false
    }

    /// `U(s)` and `∇U(s)` for `d = 2`, the fast path used by the box world.
    fn value_grad_2d(&self, s: Vec2) -> (f32, Vec2) {
        debug_assert_eq!(self.dim(), 2);
        let mut g = [0.0_f32; 2];
        let u = self.value_grad(&s.to_array(), &mut g);
        (u, Vec2::from_array(g))
    }

    /// `U` and `∇U` for a chunk of 2-D states (flat `[x, y, x, y, …]`) into separate
    /// arrays, the layout the vectorised shaping kernel reads. All four slices describe
    /// the same number of states (checked by the caller).
    fn value_grad_2d_chunk(&self, states: &[f32], u: &mut [f32], gx: &mut [f32], gy: &mut [f32]) {
        for (((s, u), gx), gy) in states.chunks_exact(2).zip(u.iter_mut()).zip(gx.iter_mut()).zip(gy.iter_mut()) {
            let (value, grad) = self.value_grad_2d(Vec2::new(s[0], s[1]));
            (*u, *gx, *gy) = (value, grad.x, grad.y);
        }
    }

    /// `U` for a chunk of 2-D states into an array (see [`Oracle::value_grad_2d_chunk`]).
    fn value_2d_chunk(&self, states: &[f32], u: &mut [f32]) {
        for (s, u) in states.chunks_exact(2).zip(u.iter_mut()) {
            *u = self.value_grad_2d(Vec2::new(s[0], s[1])).0;
        }
    }

    /// The scale `A_max` of the oracle: its largest bump amplitude, used to normalise
    /// `U` (for example the "real" dynamics' extra noise `κ·U/A_max`).
    fn scale(&self) -> f32;

    /// Global bounds on `‖∇U‖` and `‖∇²U‖`, when the oracle can give them.
    fn curvature_bounds(&self) -> Option<CurvatureBounds> {
        None
    }

    /// `U` for every state of a flat `N × d` slice, in parallel.
    fn value_batch(&self, states: &[f32], values: &mut [f32]) -> Result<(), OracleError> {
        let d = self.dim();
        let n = batch_len(states, d)?;
        check_len("values", values.len(), n)?;
        states.par_chunks(BATCH_CHUNK * d).zip(values.par_chunks_mut(BATCH_CHUNK)).for_each(|(s, v)| {
            for (si, vi) in s.chunks_exact(d).zip(v.iter_mut()) {
                *vi = self.value(si);
            }
        });
        Ok(())
    }

    /// `U` and `∇U` for every state of a flat `N × d` slice, in parallel; `grads` is
    /// `N × d`, row-major like `states`.
    fn value_grad_batch(&self, states: &[f32], values: &mut [f32], grads: &mut [f32]) -> Result<(), OracleError> {
        let d = self.dim();
        let n = batch_len(states, d)?;
        check_len("values", values.len(), n)?;
        check_len("grads", grads.len(), n * d)?;
        states
            .par_chunks(BATCH_CHUNK * d)
            .zip(values.par_chunks_mut(BATCH_CHUNK))
            .zip(grads.par_chunks_mut(BATCH_CHUNK * d))
            .for_each(|((s, v), g)| {
                if d == 2 {
                    for ((si, vi), gi) in s.chunks_exact(2).zip(v.iter_mut()).zip(g.chunks_exact_mut(2)) {
                        let (u, grad) = self.value_grad_2d(Vec2::new(si[0], si[1]));
                        *vi = u;
                        gi.copy_from_slice(&grad.to_array());
                    }
                } else {
                    for ((si, vi), gi) in s.chunks_exact(d).zip(v.iter_mut()).zip(g.chunks_exact_mut(d)) {
                        *vi = self.value_grad(si, gi);
                    }
                }
            });
        Ok(())
    }
}

/// Number of `d`-dimensional states in a flat slice, or an error if it does not divide.
pub fn batch_len(states: &[f32], d: usize) -> Result<usize, OracleError> {
    if d == 0 || !states.len().is_multiple_of(d) {
        return Err(OracleError::BufferLength {
            argument: "states",
            expected: states.len().div_ceil(d.max(1)) * d,
            got: states.len(),
        });
    }
    Ok(states.len() / d)
}

impl<O: Oracle + ?Sized> Oracle for &O {
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn value(&self, s: &[f32]) -> f32 {
        (**self).value(s)
    }
    fn value_grad(&self, s: &[f32], grad: &mut [f32]) -> f32 {
        (**self).value_grad(s, grad)
    }
    fn hessian(&self, s: &[f32], hess: &mut [f32]) -> bool {
        (**self).hessian(s, hess)
    }
    fn value_grad_2d(&self, s: Vec2) -> (f32, Vec2) {
        (**self).value_grad_2d(s)
    }
    fn value_grad_2d_chunk(&self, states: &[f32], u: &mut [f32], gx: &mut [f32], gy: &mut [f32]) {
        (**self).value_grad_2d_chunk(states, u, gx, gy)
    }
    fn value_2d_chunk(&self, states: &[f32], u: &mut [f32]) {
        (**self).value_2d_chunk(states, u)
    }
    fn scale(&self) -> f32 {
        (**self).scale()
    }
    fn curvature_bounds(&self) -> Option<CurvatureBounds> {
        (**self).curvature_bounds()
    }
}

#[cfg(test)]
mod tests;
