//! The tanh-Gaussian actor of CleanRL's `sac_continuous_action.py`: an MLP gives a
//! mean and a log-std (squashed into `[−5, 2]`), `u ~ N(μ, σ²)`, `a = a_max·tanh(u)`.
//! Every tensor has the agents in front (`[S, B, ·]`, see [`crate::Builder`]).

use tch::Tensor;

use crate::Squash;
use crate::batched::{Builder, Linear};
use crate::squash::LN_2PI;

const LOG_STD_MIN: f64 = -5.0;
const LOG_STD_MAX: f64 = 2.0;

/// The tanh-Gaussian policy.
#[derive(Debug)]
pub struct GaussianActor {
    l1: Linear,
    l2: Linear,
    mean: Linear,
    log_std: Linear,
    squash: Squash,
}

impl GaussianActor {
    /// Builds the actor's parameters with `b`; `squash` sets the action limit and the
    /// units of `log π`.
    pub fn new(b: &Builder<'_>, obs_dim: i64, act_dim: i64, hidden: i64, squash: Squash) -> Self {
        Self {
            l1: b.linear("l1", obs_dim, hidden),
            l2: b.linear("l2", hidden, hidden),
            mean: b.linear("mean", hidden, act_dim),
            log_std: b.linear("log_std", hidden, act_dim),
            squash,
        }
    }

    /// Mean and log-std of the pre-squash Gaussian, `[S, B, d]` each.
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

    /// The reparameterised sample `u = μ + σ·ε` for standard normal noise `ε`
    /// (`[S, B, d]`), with its log-probability, from one pass of the network.
    pub fn sample(&self, obs: &Tensor, noise: &Tensor) -> (Tensor, Tensor) {
        let (mean, log_std) = self.distribution(obs);
        let u = &mean + log_std.exp() * noise;
        self.squashed(&u, &mean, &log_std)
    }

    /// The squashed action and its log-probability for `u` under `N(μ, σ²)`.
    fn squashed(&self, u: &Tensor, mean: &Tensor, log_std: &Tensor) -> (Tensor, Tensor) {
        let z = (u - mean) / log_std.exp();
        let normal = (z.square() * -0.5 - log_std - 0.5 * LN_2PI).sum_dim_intlist([-1].as_slice(), false, u.kind());
        let (a, log_det) = self.squash.forward(u);
        (a, normal - log_det)
    }

    /// The deterministic action `a_max·tanh(μ)`.
    pub fn deterministic(&self, obs: &Tensor) -> Tensor {
        self.squash.action(&self.distribution(obs).0)
    }
}
