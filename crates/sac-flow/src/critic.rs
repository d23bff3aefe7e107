//! Twin Q-networks `Q_i(s, a) = MLP(concat(obs, a/a_max))` (ReLU, two hidden layers):
//! they take actions as the environment sees them and scale them themselves.
//! Every tensor has the agents in front (`[S, B, ·]`, see [`crate::Builder`]).

use tch::{Tensor, nn};

use crate::batched::{Builder, Linear};

/// One Q-network.
#[derive(Debug)]
pub struct QNet {
    l1: Linear,
    l2: Linear,
    out: Linear,
}

impl QNet {
    /// Builds its parameters with `b`.
    pub fn new(b: &Builder<'_>, obs_dim: i64, act_dim: i64, hidden: i64) -> Self {
        Self {
            l1: b.linear("l1", obs_dim + act_dim, hidden),
            l2: b.linear("l2", hidden, hidden),
            out: b.linear("out", hidden, 1),
        }
    }

    /// `Q(s, a)` as `[S, B]`, with `a` already divided by the action limit.
    pub fn forward(&self, obs: &Tensor, scaled_action: &Tensor) -> Tensor {
        let x = Tensor::cat(&[obs, scaled_action], -1);
        self.out.forward(&self.l2.forward(&self.l1.forward(&x).relu()).relu()).squeeze_dim(-1)
    }
}

/// Both critics, for actions in `[−a_max, a_max]^d`.
#[derive(Debug)]
pub struct TwinQ {
    /// First critic.
    pub q1: QNet,
    /// Second critic.
    pub q2: QNet,
    /// `a_max`: the critics read `a / a_max ∈ [−1, 1]^d`.
    pub action_limit: f64,
}

impl TwinQ {
    /// Builds both with `b` (as `q1.…` and `q2.…`), for actions up to
    /// `action_limit` in each component.
    pub fn new(b: &Builder<'_>, obs_dim: i64, act_dim: i64, hidden: i64, action_limit: f64) -> Self {
        Self {
            q1: QNet::new(&b.sub("q1"), obs_dim, act_dim, hidden),
            q2: QNet::new(&b.sub("q2"), obs_dim, act_dim, hidden),
            action_limit,
        }
    }

    /// `(Q1(s, a), Q2(s, a))` for actions `a` in the environment's units.
    pub fn both(&self, obs: &Tensor, action: &Tensor) -> (Tensor, Tensor) {
        let scaled = action / self.action_limit;
        (self.q1.forward(obs, &scaled), self.q2.forward(obs, &scaled))
    }

    /// `min(Q1, Q2)(s, a)` for actions `a` in the environment's units.
    pub fn min(&self, obs: &Tensor, action: &Tensor) -> Tensor {
        let (a, b) = self.both(obs, action);
        a.minimum(&b)
    }
}

/// Polyak averaging `θ̄ ← τ·θ + (1 − τ)·θ̄` over variables matched by name
/// (elementwise, so every agent averages its own).
pub fn polyak(target: &nn::VarStore, online: &nn::VarStore, tau: f64) {
    let online = online.variables();
    tch::no_grad(|| {
        for (name, mut t) in target.variables() {
            let src = &online[&name];
            t.copy_(&(src * tau + &t * (1.0 - tau)));
        }
    });
}
