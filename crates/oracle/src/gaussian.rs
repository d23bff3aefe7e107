//! Analytic Gaussian bumps (paper appendix) and their sums (`docs/design.md`).

use glam::Vec2;

use crate::elementary::exp;
use crate::{CurvatureBounds, Oracle, OracleError};

/// One Gaussian bump `U(s) = A·exp(−‖s − c‖² / (2σ²))` in any dimension.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianBump {
    center: Vec<f32>,
    /// The first two coordinates of the center, for the 2-D fast path.
    center_2d: Vec2,
    sigma: f32,
    amplitude: f32,
    /// `1 / (2σ²)`.
    inv_two_var: f32,
    /// `1 / σ²`.
    inv_var: f32,
}

impl GaussianBump {
    /// A bump with center `c`, width `σ > 0` and amplitude `A > 0`.
    pub fn new(center: Vec<f32>, sigma: f32, amplitude: f32) -> Result<Self, OracleError> {
        Self::validated("", center, sigma, amplitude)
    }

    /// Like [`GaussianBump::new`], with `prefix` put before field names in errors.
    pub(crate) fn validated(prefix: &str, center: Vec<f32>, sigma: f32, amplitude: f32) -> Result<Self, OracleError> {
        if center.is_empty() {
            return Err(OracleError::field(format!("{prefix}center"), "at least one coordinate", "an empty list"));
        }
        if let Some((i, c)) = center.iter().enumerate().find(|(_, c)| !c.is_finite()) {
            return Err(OracleError::field(format!("{prefix}center[{i}]"), "a finite number", c));
        }
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(OracleError::field(format!("{prefix}sigma"), "a finite number > 0", sigma));
        }
        if !(amplitude.is_finite() && amplitude > 0.0) {
            return Err(OracleError::field(format!("{prefix}amplitude"), "a finite number > 0", amplitude));
        }
        let center_2d = Vec2::new(center[0], center.get(1).copied().unwrap_or(0.0));
        Ok(Self {
            center,
            center_2d,
            sigma,
            amplitude,
            inv_two_var: 0.5 / (sigma * sigma),
            inv_var: 1.0 / (sigma * sigma),
        })
    }

    /// The center `c`.
    pub fn center(&self) -> &[f32] {
        &self.center
    }

    /// The width `σ`.
    pub fn sigma(&self) -> f32 {
        self.sigma
    }

    /// The amplitude `A`.
    pub fn amplitude(&self) -> f32 {
        self.amplitude
    }

    /// Radius of the level set `U = level`, `σ·√(2 ln(A/level))`, or `None` when the
    /// level is outside `(0, A)`.
    pub fn level_set_radius(&self, level: f32) -> Option<f32> {
        (level > 0.0 && level < self.amplitude).then(|| self.sigma * (2.0 * (self.amplitude / level).ln()).sqrt())
    }

    /// `U` and `∇U` in 2-D; the inner loop of every batched call.
    #[inline(always)]
    fn eval_2d(&self, s: Vec2) -> (f32, Vec2) {
        let r = s - self.center_2d;
        let u = self.amplitude * exp(-r.length_squared() * self.inv_two_var);
        // ∇U = −U·(s − c)/σ²
        (u, r * (-u * self.inv_var))
    }

    /// This bump's `U` and `∇U` over a chunk of 2-D states, written (`ADD = false`) or
    /// added to the outputs (`ADD = true`): a loop with no calls and no branches,
    /// which the compiler vectorises.
    #[inline(always)]
    fn chunk_2d<const ADD: bool>(&self, states: &[f32], u: &mut [f32], gx: &mut [f32], gy: &mut [f32]) {
        let (cx, cy, a, k, kv) = (self.center_2d.x, self.center_2d.y, self.amplitude, self.inv_two_var, self.inv_var);
        // Indexed over slices cut to one length (no bounds checks, no iterator
        // adapters), so the loop is whole wherever it is inlined.
        let n = u.len().min(gx.len()).min(gy.len()).min(states.len() / 2);
        let (states, u, gx, gy) = (&states[..2 * n], &mut u[..n], &mut gx[..n], &mut gy[..n]);
        for i in 0..n {
            let (rx, ry) = (states[2 * i] - cx, states[2 * i + 1] - cy);
            let ub = a * exp(-(rx * rx + ry * ry) * k);
            let m = -ub * kv;
            if ADD {
                (u[i], gx[i], gy[i]) = (u[i] + ub, gx[i] + rx * m, gy[i] + ry * m);
            } else {
                (u[i], gx[i], gy[i]) = (ub, rx * m, ry * m);
            }
        }
    }

    /// This bump's `U` over a chunk of 2-D states, written or added.
    #[inline(always)]
    fn values_2d<const ADD: bool>(&self, states: &[f32], u: &mut [f32]) {
        let (cx, cy, a, k) = (self.center_2d.x, self.center_2d.y, self.amplitude, self.inv_two_var);
        for (s, u) in states.chunks_exact(2).zip(u.iter_mut()) {
            let (rx, ry) = (s[0] - cx, s[1] - cy);
            let ub = a * exp(-(rx * rx + ry * ry) * k);
            *u = if ADD { *u + ub } else { ub };
        }
    }

    #[inline(always)]
    fn sq_dist(&self, s: &[f32]) -> f32 {
        debug_assert_eq!(s.len(), self.center.len());
        s.iter().zip(&self.center).map(|(a, c)| (a - c) * (a - c)).sum()
    }

    /// Adds this bump's `U`, `∇U` (and, if given, `∇²U`) at `s` to the outputs.
    fn accumulate(&self, s: &[f32], grad: &mut [f32], hess: Option<&mut [f32]>) -> f32 {
        let u = self.amplitude * exp(-self.sq_dist(s) * self.inv_two_var);
        for ((g, a), c) in grad.iter_mut().zip(s).zip(&self.center) {
            *g -= u * (a - c) * self.inv_var;
        }
        if let Some(h) = hess {
            // ∇²U = (U/σ²)·((s − c)(s − c)ᵀ/σ² − I)
            let d = s.len();
            for i in 0..d {
                for j in 0..d {
                    let rr = (s[i] - self.center[i]) * (s[j] - self.center[j]) * self.inv_var;
                    let delta = if i == j { 1.0 } else { 0.0 };
                    h[i * d + j] += u * self.inv_var * (rr - delta);
                }
            }
        }
        u
    }

    /// `sup ‖∇U‖ = A/(σ√e)` (at `‖s − c‖ = σ`) and `sup ‖∇²U‖_op = A/σ²` (at the center).
    fn bounds(&self) -> CurvatureBounds {
        CurvatureBounds {
            grad_sup: self.amplitude / (self.sigma * std::f32::consts::E.sqrt()),
            hessian_sup: self.amplitude * self.inv_var,
        }
    }
}

impl Oracle for GaussianBump {
    fn dim(&self) -> usize {
        self.center.len()
    }

    fn value(&self, s: &[f32]) -> f32 {
        self.amplitude * exp(-self.sq_dist(s) * self.inv_two_var)
    }

    fn value_grad(&self, s: &[f32], grad: &mut [f32]) -> f32 {
        grad.fill(0.0);
        self.accumulate(s, grad, None)
    }

    fn hessian(&self, s: &[f32], hess: &mut [f32]) -> bool {
        hess.fill(0.0);
        let mut grad = [0.0_f32; 0];
        self.accumulate(s, &mut grad, Some(hess));
        true
    }

    #[inline]
    fn value_grad_2d(&self, s: Vec2) -> (f32, Vec2) {
        self.eval_2d(s)
    }

    #[inline(always)]
    fn value_grad_2d_chunk(&self, states: &[f32], u: &mut [f32], gx: &mut [f32], gy: &mut [f32]) {
        self.chunk_2d::<false>(states, u, gx, gy);
    }

    fn value_2d_chunk(&self, states: &[f32], u: &mut [f32]) {
        self.values_2d::<false>(states, u);
    }

    fn scale(&self) -> f32 {
        self.amplitude
    }

    fn curvature_bounds(&self) -> Option<CurvatureBounds> {
        Some(self.bounds())
    }
}

/// A sum of Gaussian bumps `U(s) = Σ_k A_k·exp(−‖s − c_k‖² / (2σ_k²))`: smooth (C^∞),
/// so the assumptions of the paper's theory hold.
#[derive(Debug, Clone, PartialEq)]
pub struct BumpSum {
    bumps: Vec<GaussianBump>,
}

impl BumpSum {
    /// The sum of one or more bumps of the same dimension.
    pub fn new(bumps: Vec<GaussianBump>) -> Result<Self, OracleError> {
        let Some(first) = bumps.first() else {
            return Err(OracleError::field("bumps", "at least one bump", "an empty list"));
        };
        let d = first.dim();
        if let Some((i, b)) = bumps.iter().enumerate().find(|(_, b)| b.dim() != d) {
            return Err(OracleError::field(
                format!("bumps[{i}].center"),
                format!("{d} coordinates, like bumps[0]"),
                b.dim(),
            ));
        }
        Ok(Self { bumps })
    }

    /// The bumps of the sum.
    pub fn bumps(&self) -> &[GaussianBump] {
        &self.bumps
    }
}

impl Oracle for BumpSum {
    fn dim(&self) -> usize {
        self.bumps[0].dim()
    }

    fn value(&self, s: &[f32]) -> f32 {
        self.bumps.iter().map(|b| b.value(s)).sum()
    }

    fn value_grad(&self, s: &[f32], grad: &mut [f32]) -> f32 {
        grad.fill(0.0);
        self.bumps.iter().map(|b| b.accumulate(s, grad, None)).sum()
    }

    fn hessian(&self, s: &[f32], hess: &mut [f32]) -> bool {
        hess.fill(0.0);
        let mut grad = [0.0_f32; 0];
        for b in &self.bumps {
            b.accumulate(s, &mut grad, Some(hess));
        }
        true
    }

    #[inline]
    fn value_grad_2d(&self, s: Vec2) -> (f32, Vec2) {
        self.bumps.iter().fold((0.0, Vec2::ZERO), |(u, g), b| {
            let (ub, gb) = b.eval_2d(s);
            (u + ub, g + gb)
        })
    }

    #[inline(always)]
    fn value_grad_2d_chunk(&self, states: &[f32], u: &mut [f32], gx: &mut [f32], gy: &mut [f32]) {
        let (first, rest) = self.bumps.split_first().expect("a sum has at least one bump");
        first.chunk_2d::<false>(states, u, gx, gy);
        for b in rest {
            b.chunk_2d::<true>(states, u, gx, gy);
        }
    }

    fn value_2d_chunk(&self, states: &[f32], u: &mut [f32]) {
        let (first, rest) = self.bumps.split_first().expect("a sum has at least one bump");
        first.values_2d::<false>(states, u);
        for b in rest {
            b.values_2d::<true>(states, u);
        }
    }

    fn scale(&self) -> f32 {
        self.bumps.iter().map(|b| b.amplitude).fold(0.0, f32::max)
    }

    /// Triangle inequality over the bumps: `G = Σ A_k/(σ_k√e)`, `H = Σ A_k/σ_k²`.
    fn curvature_bounds(&self) -> Option<CurvatureBounds> {
        Some(self.bumps.iter().map(GaussianBump::bounds).fold(
            CurvatureBounds { grad_sup: 0.0, hessian_sup: 0.0 },
            |acc, b| CurvatureBounds {
                grad_sup: acc.grad_sup + b.grad_sup,
                hessian_sup: acc.hessian_sup + b.hessian_sup,
            },
        ))
    }
}
