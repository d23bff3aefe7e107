//! The tanh squash shared by both actors, `a = a_max·tanh(x)`, and the units in
//! which the policy's log-probability (and so its entropy) is measured.
//!
//! `log π` is a density, so it depends on the space it is a density over. Over the
//! normalised action `ã = tanh(x) ∈ [−1, 1]^d` the largest possible entropy is
//! `d·log 2`; over the scaled action `a = a_max·ã` every entropy is lower by
//! `d·log(1/a_max)`. With `a_max = 0.1` in 2-D, every scaled entropy is at most
//! `log 0.04 ≈ −3.2`, so the soft value's per-step term `−α·log π` is always a
//! cost. `docs/design.md` says why that matters in a task that can end.

use serde::{Deserialize, Serialize};
use tch::Tensor;

/// `log(2π)`, for the Gaussian densities of both actors.
pub(crate) const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Which action's density `log π` is.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EntropyUnits {
    /// The density of the normalised action `tanh(x) ∈ [−1, 1]^d`: the soft value's
    /// entropy term does not depend on the action limit.
    #[default]
    Normalized,
    /// The density of the scaled action `a_max·tanh(x)` (CleanRL's form):
    /// `log π_scaled = log π_normalized − d·log a_max`.
    Scaled,
}

/// The squash `x ↦ a_max·tanh(x)` with its log-determinant in the chosen units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Squash {
    /// `a_max`: actions lie in `[−a_max, a_max]^d`.
    pub action_limit: f64,
    /// The units of `log π`.
    pub entropy_of: EntropyUnits,
}

impl Squash {
    /// The squash to `[−action_limit, action_limit]^d`, `log π` in `entropy_of` units.
    pub fn new(action_limit: f64, entropy_of: EntropyUnits) -> Self {
        Self { action_limit, entropy_of }
    }

    /// What the units add to `log π` relative to the normalised action:
    /// `0`, or `−d·log a_max` for the scaled action.
    pub fn log_prob_offset(&self, act_dim: i64) -> f64 {
        match self.entropy_of {
            EntropyUnits::Normalized => 0.0,
            EntropyUnits::Scaled => -(act_dim as f64) * self.action_limit.ln(),
        }
    }

    /// `a = a_max·tanh(x)` (`[B, d]`) and `Σ_i log|∂a_i/∂x_i|` per row (`[B]`):
    /// `Σ log(1 − tanh²x + 1e-6)`, plus `d·log a_max` in scaled units. The `1e-6`
    /// keeps the logarithm finite where `tanh` saturates; it sits inside the
    /// normalised term, so the two units differ by exactly `d·log a_max`.
    pub fn forward(&self, x: &Tensor) -> (Tensor, Tensor) {
        let y = x.tanh();
        let d = *x.size().last().expect("actions have a last dimension");
        let log_det = (-y.square() + 1.0 + 1e-6).log().sum_dim_intlist([-1].as_slice(), false, y.kind())
            - self.log_prob_offset(d);
        (y * self.action_limit, log_det)
    }

    /// The deterministic image `a_max·tanh(x)`, without the log-determinant.
    pub fn action(&self, x: &Tensor) -> Tensor {
        x.tanh() * self.action_limit
    }
}
