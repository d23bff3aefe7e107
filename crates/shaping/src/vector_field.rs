//! The vector-field reward of paper Eq. (1): gradient alignment plus rotational flow.

use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::{ShapingError, SkewMatrix};

/// `(|tanh x|, 1 − |tanh x|)` from one exponential, the hot path of every reward.
///
/// With `e = exp(−2|x|)`: `|tanh x| = (1 − e)/(1 + e)` and `1 − |tanh x| = 2e/(1 + e)`
/// (no cancellation in the second). Below `|x| = 1/16` the odd Taylor series to `x⁷`
/// is used instead, so tiny `|x|` keeps full relative precision (error < 1e-12).
/// `libm`'s `tanhf` is an opaque call that costs about as much as the whole rest of
/// the reward and blocks vectorisation; this uses the vectorisable
/// [`oracle::elementary::exp`].
#[inline(always)]
pub(crate) fn tanh_abs_and_complement(x: f32) -> (f32, f32) {
    let ax = x.abs();
    let x2 = ax * ax;
    let t_series = ax * (1.0 + x2 * (-1.0 / 3.0 + x2 * (2.0 / 15.0 - x2 * (17.0 / 315.0))));
    let e = oracle::elementary::exp(-2.0 * ax);
    let inv = 1.0 / (1.0 + e);
    let (t_exp, c_exp) = ((1.0 - e) * inv, 2.0 * e * inv);
    // Both branches are computed so that this is a select, not a jump: the batched
    // loops stay vectorised.
    let small = ax < 0.0625;
    (if small { t_series } else { t_exp }, if small { 1.0 - t_series } else { c_exp })
}

/// `α(s) = sign(U_mid − U)·tanh|U − U_mid| = tanh(U_mid − U)` (paper §4): positive
/// below the target level, negative above it, zero on it.
#[inline(always)]
pub fn alpha(u: f32, u_mid: f32) -> f32 {
    let d = u - u_mid;
    -tanh_abs_and_complement(d).0.copysign(d)
}

/// `β(s) = 1 − |tanh(U − U_mid)|` (paper §4): 1 on the level set, in `(0, 1]` elsewhere
/// (it underflows to 0 in `f32` only when `|U − U_mid| > 44`).
#[inline(always)]
pub fn beta(u: f32, u_mid: f32) -> f32 {
    tanh_abs_and_complement(u - u_mid).1
}

/// The potential `Ψ(s) = log cosh(|U − U_mid|)` of Theorem 1. Below `|x| = 1/4` the
/// series `x²/2 − x⁴/12 + x⁶/45 − 17x⁸/2520` (error < 1e-9) avoids the cancellation
/// of the closed form, which is `|x| + log(1 + e^{−2|x|}) − log 2` (no overflow).
#[inline]
pub fn psi(u: f32, u_mid: f32) -> f32 {
    let x = (u - u_mid).abs();
    if x < 0.25 {
        let x2 = x * x;
        x2 * (0.5 + x2 * (-1.0 / 12.0 + x2 * (1.0 / 45.0 - x2 * (17.0 / 2520.0))))
    } else {
        x + (-2.0 * x).exp().ln_1p() - std::f32::consts::LN_2
    }
}

/// How the alignment term is computed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Alignment {
    /// The paper's term `α(s)⟨∇U(s), Δs⟩`.
    #[default]
    Gradient,
    /// The exact potential difference `−(Ψ(s') − Ψ(s))`, which the first term
    /// approximates to second order (Theorem 1, claim 1): a true potential-based
    /// shaping (Ng et al. 1999), offered as an ablation.
    PotentialDifference,
}

/// The two terms of the vector-field reward for one transition.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Terms {
    /// `k_align·α(s)⟨∇U(s), Δs⟩` (or `−k_align·(Ψ(s') − Ψ(s))`).
    pub alignment: f32,
    /// `k_rot·β(s)⟨W∇U(s), Δs⟩`.
    pub rotation: f32,
}

impl Terms {
    /// The shaping reward `r'`, the sum of both terms.
    pub fn total(&self) -> f32 {
        self.alignment + self.rotation
    }
}

/// The vector-field reward `r' = k_align·α(s)⟨∇U(s), Δs⟩ + k_rot·β(s)⟨W∇U(s), Δs⟩`.
#[derive(Debug, Clone, PartialEq)]
pub struct VectorField {
    /// The target level `U_mid`.
    pub u_mid: f32,
    /// Weight of the alignment term.
    pub k_align: f32,
    /// Weight of the rotational term.
    pub k_rot: f32,
    /// The skew-symmetric matrix of the rotational flow.
    pub w: SkewMatrix,
    /// Which alignment term to use.
    pub alignment: Alignment,
}

impl VectorField {
    /// The paper's reward: `k_align = k_rot = 1`, the gradient alignment term.
    pub fn new(u_mid: f32, w: SkewMatrix) -> Result<Self, ShapingError> {
        let field = Self { u_mid, k_align: 1.0, k_rot: 1.0, w, alignment: Alignment::Gradient };
        field.validate()?;
        Ok(field)
    }

    /// Sets the weights of both terms.
    pub fn with_coefficients(mut self, k_align: f32, k_rot: f32) -> Result<Self, ShapingError> {
        (self.k_align, self.k_rot) = (k_align, k_rot);
        self.validate()?;
        Ok(self)
    }

    /// Chooses the alignment term.
    pub fn with_alignment(mut self, alignment: Alignment) -> Self {
        self.alignment = alignment;
        self
    }

    pub(crate) fn validate(&self) -> Result<(), ShapingError> {
        for (name, x) in [("u_mid", self.u_mid), ("k_align", self.k_align), ("k_rot", self.k_rot)] {
            if !x.is_finite() {
                return Err(ShapingError::field(name, "a finite number", x));
            }
        }
        Ok(())
    }

    /// Whether the reward needs `U(s')` (only the potential-difference form does).
    pub fn needs_next_value(&self) -> bool {
        self.alignment == Alignment::PotentialDifference
    }

    /// Both terms in 2-D from `U(s)`, `∇U(s)`, `U(s')` and `Δs = s' − s`.
    #[inline(always)]
    pub fn terms_2d(&self, u: f32, grad: Vec2, u_next: f32, delta: Vec2) -> Terms {
        self.planar().terms(self.alignment, u, grad, u_next, delta)
    }

    /// The 2-D reward with its constants copied out, so that a batched loop keeps
    /// them in registers (no bounds check on `W` per transition). Needs a 2×2 `W`.
    #[inline(always)]
    pub fn planar(&self) -> PlanarField {
        debug_assert_eq!(self.w.dim(), 2);
        PlanarField { u_mid: self.u_mid, k_align: self.k_align, k_rot: self.k_rot, w01: self.w.get(0, 1) }
    }

    /// The field `F(s) = k_align·α(s)∇U(s) + k_rot·β(s)W∇U(s)` in 2-D, whose inner
    /// product with `Δs` is the reward of the gradient alignment form: the
    /// direction the shaping pays for (drawn as arrows in figures and recordings).
    pub fn field_2d(&self, u: f32, grad: Vec2) -> Vec2 {
        let along = self.k_align * alpha(u, self.u_mid) * grad;
        along + self.k_rot * beta(u, self.u_mid) * self.w.apply_2d(grad)
    }

    /// Both terms in any dimension from `U(s)`, `∇U(s)`, `U(s')` and `Δs`.
    #[inline]
    pub fn terms(&self, u: f32, grad: &[f32], u_next: f32, delta: &[f32]) -> Terms {
        let d = u - self.u_mid;
        let (t_abs, beta) = tanh_abs_and_complement(d);
        let alignment = match self.alignment {
            Alignment::Gradient => -t_abs.copysign(d) * grad.iter().zip(delta).map(|(g, x)| g * x).sum::<f32>(),
            Alignment::PotentialDifference => psi(u, self.u_mid) - psi(u_next, self.u_mid),
        };
        let rotation = beta * self.w.bilinear(grad, delta);
        Terms { alignment: self.k_align * alignment, rotation: self.k_rot * rotation }
    }

    /// Both terms in any dimension, with the rotation `W = u vᵀ − v uᵀ` of the plane
    /// spanned by orthonormal `u`, `v` in place of [`VectorField::w`]: the reward of a
    /// policy conditioned on its rotation plane, which changes from episode to
    /// episode. Equal to [`VectorField::terms`] with `w` =
    /// [`SkewMatrix::from_plane`]`(u, v)` (to rounding).
    #[inline]
    pub fn terms_in_plane(&self, u: f32, grad: &[f32], u_next: f32, delta: &[f32], plane: (&[f32], &[f32])) -> Terms {
        let d = u - self.u_mid;
        let (t_abs, beta) = tanh_abs_and_complement(d);
        let alignment = match self.alignment {
            Alignment::Gradient => -t_abs.copysign(d) * grad.iter().zip(delta).map(|(g, x)| g * x).sum::<f32>(),
            Alignment::PotentialDifference => psi(u, self.u_mid) - psi(u_next, self.u_mid),
        };
        let rotation = beta * crate::skew::plane_bilinear(plane.0, plane.1, grad, delta);
        Terms { alignment: self.k_align * alignment, rotation: self.k_rot * rotation }
    }
}

/// The 2-D vector-field reward with `W = [[0, w01], [−w01, 0]]`, a small `Copy`
/// value for the inner loops of batched callers (see [`VectorField::planar`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarField {
    u_mid: f32,
    k_align: f32,
    k_rot: f32,
    w01: f32,
}

impl PlanarField {
    /// Both terms from `U(s)`, `∇U(s)`, `U(s')` (used by the potential-difference
    /// alignment only) and `Δs`.
    #[inline(always)]
    pub fn terms(self, alignment: Alignment, u: f32, grad: Vec2, u_next: f32, delta: Vec2) -> Terms {
        let d = u - self.u_mid;
        let (t_abs, beta) = tanh_abs_and_complement(d);
        let alignment = match alignment {
            // α = tanh(U_mid − U) = −sign(U − U_mid)·|tanh(U − U_mid)|
            Alignment::Gradient => -t_abs.copysign(d) * grad.dot(delta),
            Alignment::PotentialDifference => psi(u, self.u_mid) - psi(u_next, self.u_mid),
        };
        // W∇U = (w01·∂yU, −w01·∂xU)
        let rotation = beta * (self.w01 * (grad.y * delta.x - grad.x * delta.y));
        Terms { alignment: self.k_align * alignment, rotation: self.k_rot * rotation }
    }
}
