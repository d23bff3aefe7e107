//! The state-intrinsic baseline of paper §5 (ii): reward high uncertainty directly,
//! with a penalty for unsafe states; and the pessimistic reward that penalises
//! uncertainty.

use crate::ShapingError;

/// `r' = U(s') − λ_unsafe·1{U(s') > U_mid + ε}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateIntrinsic {
    /// The target level `U_mid`.
    pub u_mid: f32,
    /// The penalty `λ_unsafe` for an unsafe next state.
    pub lambda_unsafe: f32,
    /// The margin `ε` above `U_mid` where states count as unsafe.
    pub epsilon: f32,
}

impl StateIntrinsic {
    /// The defaults of `docs/design.md`: `λ_unsafe = 10`, `ε = 0.1`.
    pub fn new(u_mid: f32) -> Result<Self, ShapingError> {
        Self { u_mid, lambda_unsafe: 10.0, epsilon: 0.1 }.validated()
    }

    pub(crate) fn validated(self) -> Result<Self, ShapingError> {
        if !self.u_mid.is_finite() {
            return Err(ShapingError::field("u_mid", "a finite number", self.u_mid));
        }
        for (name, x) in [("lambda_unsafe", self.lambda_unsafe), ("epsilon", self.epsilon)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(ShapingError::field(name, "a finite number >= 0", x));
            }
        }
        Ok(self)
    }

    /// Whether a next state with uncertainty `u_next` is unsafe.
    #[inline(always)]
    pub fn is_unsafe(&self, u_next: f32) -> bool {
        u_next > self.u_mid + self.epsilon
    }

    /// The reward from `U(s')`.
    #[inline(always)]
    pub fn reward(&self, u_next: f32) -> f32 {
        if self.is_unsafe(u_next) { u_next - self.lambda_unsafe } else { u_next }
    }
}

/// The pessimistic reward of offline model-based RL: `r' = −λ·U(s')`, a penalty on
/// the model's uncertainty that keeps a policy inside the data (the paper's
/// Figure 1a, the behaviour the vector field is meant to escape).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pessimistic {
    /// The penalty weight `λ`.
    pub lambda: f32,
}

impl Pessimistic {
    pub(crate) fn validated(self) -> Result<Self, ShapingError> {
        if !(self.lambda.is_finite() && self.lambda >= 0.0) {
            return Err(ShapingError::field("lambda", "a finite number >= 0", self.lambda));
        }
        Ok(self)
    }

    /// The reward from `U(s')`.
    #[inline(always)]
    pub fn reward(&self, u_next: f32) -> f32 {
        -self.lambda * u_next
    }
}
