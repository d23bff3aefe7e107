//! The tanh-Gaussian actor of CleanRL's `sac_continuous_action.py`: an MLP gives a
//! mean and a log-std (squashed into `[−5, 2]`), `u ~ N(μ, σ²)`, `a = a_max·tanh(u)`.

use tch::Tensor;
use tch::nn::{self, Module};

use crate::Squash;
use crate::squash::LN_2PI;

const LOG_STD_MIN: f64 = -5.0;
const LOG_STD_MAX: f64 = 2.0;

/// The tanh-Gaussian policy.
#[derive(Debug)]
pub struct GaussianActor {
    l1: nn::Linear,
    l2: nn::Linear,
    mean: nn::Linear,
    log_std: nn::Linear,
    squash: Squash,
}

impl GaussianActor {
    /// Builds the actor under `p`; `squash` sets the action limit and the units of `log π`.
    pub fn new(p: &nn::Path<'_>, obs_dim: i64, act_dim: i64, hidden: i64, squash: Squash) -> Self {
        Self {
            l1: nn::linear(p / "l1", obs_dim, hidden, Default::default()),
            l2: nn::linear(p / "l2", hidden, hidden, Default::default()),
            mean: nn::linear(p / "mean", hidden, act_dim, Default::default()),
            log_std: nn::linear(p / "log_std", hidden, act_dim, Default::default()),
            squash,
        }
    }

    /// Mean and log-std of the pre-squash Gaussian.
    pub fn distribution(&self, obs: &Tensor) -> (Tensor, Tensor) {
        let h = self.l2.forward(&self.l1.forward(obs).relu()).relu();
        let log_std = self.log_std.forward(&h).tanh();
        (self.mean.forward(&h), (log_std + 1.0) * (0.5 * (LOG_STD_MAX - LOG_STD_MIN)) + LOG_STD_MIN)
    }

    /// `a = a_max·tanh(u)` for a given pre-squash `u`, and `log π(a|s)` in the
    /// squash's units: `log N(u; μ, σ²) − Σ log(1 − tanh²u + 1e-6)`, minus
    /// `d·log a_max` for the scaled action.
    pub fn action_and_log_prob(&self, obs: &Tensor, u: &Tensor) -> (Tensor, Tensor) {
        let (mean, log_std) = self.distribution(obs);
        self.squashed(u, &mean, &log_std)
    }

    /// A reparameterised sample `u = μ + σ·ε` with its log-probability, from one pass
    /// of the network.
    pub fn sample(&self, obs: &Tensor) -> (Tensor, Tensor) {
        let (mean, log_std) = self.distribution(obs);
        let u = &mean + log_std.exp() * mean.randn_like();
        self.squashed(&u, &mean, &log_std)
    }

    /// The squashed action and its log-probability for `u` under `N(μ, σ²)`.
    fn squashed(&self, u: &Tensor, mean: &Tensor, log_std: &Tensor) -> (Tensor, Tensor) {
        let z = (u - mean) / log_std.exp();
        let normal = (z.square() * -0.5 - log_std - 0.5 * LN_2PI).sum_dim_intlist([1].as_slice(), false, u.kind());
        let (a, log_det) = self.squash.forward(u);
        (a, normal - log_det)
    }

    /// The deterministic action `a_max·tanh(μ)`.
    pub fn deterministic(&self, obs: &Tensor) -> Tensor {
        self.squash.action(&self.distribution(obs).0)
    }
}
