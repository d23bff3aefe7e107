//! `SacConfig`: every hyperparameter of the learner, with the paper's Table 1 as
//! the defaults (`SacConfig::paper()`), all settable from JSON.

use serde::{Deserialize, Serialize};

use crate::{EntropyUnits, SacError};

/// How the invertible linear layer of each flow block starts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinearInit {
    /// `W = I` (an orthogonal matrix): with the zero-initialised couplings the whole
    /// flow starts as the identity before the squash.
    #[default]
    Identity,
    /// A random orthogonal matrix (QR of a Gaussian matrix, seeded), then LU.
    RandomOrthogonal,
}

/// The form of the temperature loss.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TemperatureLoss {
    /// `−log α·(log π + H̄)` (Haarnoja et al.'s code): the gradient in
    /// `log α` does not depend on `α`.
    #[default]
    LogAlpha,
    /// `−α·(log π + H̄)` (CleanRL's form): the same sign, a step in `log α`
    /// scaled by `α`, so a small temperature moves slowly.
    Alpha,
}

/// The shape of the normalizing-flow actor; `Default` is the paper's Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlowConfig {
    /// Number of blocks `K` (PLU linear + affine coupling each).
    pub blocks: usize,
    /// Width of the encoder and of the coupling MLPs.
    pub hidden: usize,
    /// Size `e` of the state embedding shared by all blocks.
    pub embed: usize,
    /// Initialisation of the invertible linear layers.
    pub linear_init: LinearInit,
}

impl Default for FlowConfig {
    fn default() -> Self {
        Self { blocks: 32, hidden: 256, embed: 64, linear_init: LinearInit::Identity }
    }
}

impl FlowConfig {
    /// The paper's flow with `blocks` blocks.
    pub fn with_blocks(blocks: usize) -> Self {
        Self { blocks, ..Self::default() }
    }
}

/// Which policy network the agent uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ActorConfig {
    /// The normalizing-flow actor of `docs/design.md`.
    Flow(FlowConfig),
    /// The tanh-Gaussian actor of CleanRL's SAC.
    Gaussian {
        /// Width of its two hidden layers.
        #[serde(default = "gaussian_hidden")]
        hidden: usize,
    },
}

fn gaussian_hidden() -> usize {
    256
}

/// Every hyperparameter of SAC; `Default` is the paper's Table 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// The policy network.
    pub actor: ActorConfig,
    /// Width of the critics' two hidden layers.
    pub critic_hidden: usize,
    /// Actor learning rate (Table 1: 1e-6).
    pub actor_lr: f64,
    /// Critic learning rate (Table 1: 5e-4).
    pub critic_lr: f64,
    /// Temperature learning rate (Table 1: 2e-3).
    pub alpha_lr: f64,
    /// Discount `γ` (0.99).
    pub gamma: f64,
    /// Polyak rate `τ` of the target critics (1e-4).
    pub tau: f64,
    /// Gradient-norm clip of every network (30); `null` in JSON: no clipping.
    pub max_grad_norm: Option<f64>,
    /// Minibatch size (256).
    pub batch_size: usize,
    /// Replay capacity (10⁶).
    pub replay_capacity: usize,
    /// Actions lie in `[−action_limit, action_limit]^d` (0.1).
    pub action_limit: f64,
    /// Target entropy `H̄` of the temperature loss (−8), in the units of `entropy_of`.
    pub target_entropy: f64,
    /// Which action's density `log π` is, and so in which units the entropy and
    /// `target_entropy` are read: `normalized` (`tanh(x) ∈ [−1, 1]^d`, the default)
    /// or `scaled` (`a_max·tanh(x)`, lower by `d·log(1/a_max)`).
    pub entropy_of: EntropyUnits,
    /// Initial temperature `α₀` (0.1).
    pub initial_alpha: f64,
    /// The form of the temperature loss (`log_alpha`).
    pub temperature_loss: TemperatureLoss,
    /// Standard deviation of the flow's base distribution when sampling (the
    /// paper's "initial temperature" 1.0).
    pub base_std: f64,
    /// Whether the critic target bootstraps through a truncation (the horizon).
    pub bootstrap_at_horizon: bool,
    /// Seed of libtorch's generator and of the replay sampling.
    pub seed: u64,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self::paper()
    }
}

impl SacConfig {
    /// The paper's Table 1 (flow actor with 32 blocks of width 256).
    pub fn paper() -> Self {
        Self {
            actor: ActorConfig::Flow(FlowConfig::default()),
            critic_hidden: 256,
            actor_lr: 1e-6,
            critic_lr: 5e-4,
            alpha_lr: 2e-3,
            gamma: 0.99,
            tau: 1e-4,
            max_grad_norm: Some(30.0),
            batch_size: 256,
            replay_capacity: 1_000_000,
            action_limit: 0.1,
            target_entropy: -8.0,
            entropy_of: EntropyUnits::Normalized,
            initial_alpha: 0.1,
            temperature_loss: TemperatureLoss::LogAlpha,
            base_std: 1.0,
            bootstrap_at_horizon: true,
            seed: 0,
        }
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), SacError> {
        let positive = |name: &str, x: f64| {
            if x.is_finite() && x > 0.0 { Ok(()) } else { Err(SacError::field(name, "a finite number > 0", x)) }
        };
        positive("actor_lr", self.actor_lr)?;
        positive("critic_lr", self.critic_lr)?;
        positive("alpha_lr", self.alpha_lr)?;
        if let Some(norm) = self.max_grad_norm {
            positive("max_grad_norm", norm)?;
        }
        positive("action_limit", self.action_limit)?;
        positive("initial_alpha", self.initial_alpha)?;
        positive("base_std", self.base_std)?;
        if !(0.0..=1.0).contains(&self.gamma) {
            return Err(SacError::field("gamma", "a number in [0, 1]", self.gamma));
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(SacError::field("tau", "a number in (0, 1]", self.tau));
        }
        if !self.target_entropy.is_finite() {
            return Err(SacError::field("target_entropy", "a finite number", self.target_entropy));
        }
        let size = |name: &str, x: usize, max: usize| {
            if (1..=max).contains(&x) {
                Ok(())
            } else {
                Err(SacError::field(name, format!("at least 1 and at most {max}"), x))
            }
        };
        size("batch_size", self.batch_size, limits::BATCH)?;
        size("replay_capacity", self.replay_capacity, limits::REPLAY)?;
        size("critic_hidden", self.critic_hidden, limits::WIDTH)?;
        match self.actor {
            ActorConfig::Flow(FlowConfig { blocks, hidden, embed, .. }) => {
                size("actor.blocks", blocks, limits::BLOCKS)?;
                size("actor.hidden", hidden, limits::WIDTH)?;
                size("actor.embed", embed, limits::WIDTH)?;
            }
            ActorConfig::Gaussian { hidden } => size("actor.hidden", hidden, limits::WIDTH)?,
        }
        Ok(())
    }
}

/// What one agent of a learner needs in memory, in bytes, estimated from its
/// config before anything is built: the estimate a caller checks against the
/// memory it has, so that a config too big for the machine is refused with the
/// fields that drive it rather than failing inside libtorch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    /// The actor's and the critics' parameters with their gradients and Adam
    /// moments, and the target critics (`critic_hidden`, `actor.*`).
    pub networks: f64,
    /// The replay buffer at its fullest, with room for its storage to grow
    /// (`replay_capacity`, or fewer transitions when a run takes fewer).
    pub replay: f64,
    /// One update's minibatch and activations, kept for the backward pass
    /// (`batch_size` times the widths).
    pub update: f64,
}

impl MemoryEstimate {
    /// All of it.
    pub fn total(&self) -> f64 {
        self.networks + self.replay + self.update
    }
}

impl SacConfig {
    /// The parameters of the actor and of one twin critic (both Q-networks), for
    /// observations of `obs_dim` and actions of `act_dim` numbers (the layers of
    /// [`crate::GaussianActor`], [`crate::FlowActor`] and [`crate::TwinQ`]).
    pub fn parameter_counts(&self, obs_dim: usize, act_dim: usize) -> (f64, f64) {
        let linear = |i: usize, o: usize| (i as f64 + 1.0) * o as f64;
        let (od, ad, hc) = (obs_dim, act_dim, self.critic_hidden);
        let actor = match self.actor {
            ActorConfig::Gaussian { hidden: h } => linear(od, h) + linear(h, h) + 2.0 * linear(h, ad),
            ActorConfig::Flow(FlowConfig { blocks, hidden: h, embed: e, .. }) => {
                let encoder = linear(od, h) + linear(h, h) + linear(h, e) + 4.0 * h as f64;
                // Each block: its two conditioners (scale and shift: the embedding and
                // the first half of the action in, the second half out, two layer
                // norms) and the LU factors of its linear map.
                let c = ad.div_ceil(2);
                let conditioner = linear(c + e, h) + linear(h, h) + linear(h, ad - c) + 4.0 * h as f64;
                let block = 2.0 * conditioner + (2 * ad * ad + ad) as f64;
                encoder + blocks as f64 * block
            }
        };
        let critic = 2.0 * (linear(od + ad, hc) + linear(hc, hc) + linear(hc, 1));
        (actor, critic)
    }

    /// What one agent of this config needs, for observations of `obs_dim` and
    /// actions of `act_dim` numbers, with a replay buffer that will hold at most
    /// `transitions` (the run's environment steps, when below `replay_capacity`).
    pub fn memory(&self, obs_dim: usize, act_dim: usize, transitions: usize) -> MemoryEstimate {
        const F32: f64 = 4.0;
        let (actor, critic) = self.parameter_counts(obs_dim, act_dim);
        // Trained: value, gradient and two moments; the target critic: value only.
        let networks = F32 * (4.0 * actor + 5.0 * critic);
        let width = (2 * obs_dim + act_dim + 3) as f64;
        // Storage that grows by doubling may hold twice what it needs.
        let replay = 2.0 * F32 * width * self.replay_capacity.min(transitions.max(1)) as f64;
        let actor_layers = match self.actor {
            ActorConfig::Gaussian { hidden } => 2.0 * hidden as f64,
            ActorConfig::Flow(FlowConfig { blocks, hidden, embed, .. }) => {
                (2 * hidden + embed) as f64 + blocks as f64 * (4 * hidden + 4 * act_dim) as f64
            }
        };
        // Both Q-networks' two hidden layers, evaluated for the critic's loss, its
        // target and the actor's loss; the actor for two actions; each activation
        // kept with its gradient.
        let per_sample = 2.0 * (3.0 * 2.0 * 2.0 * self.critic_hidden as f64 + 2.0 * actor_layers) + 2.0 * width;
        let update = F32 * self.batch_size as f64 * per_sample;
        MemoryEstimate { networks, replay, update }
    }
}

/// Upper bounds on the learner's sizes, far above any sensible run, so that a
/// typo fails with an error naming the field instead of an allocation abort.
pub mod limits {
    /// Transitions in one gradient update (`batch_size`).
    pub const BATCH: usize = 1 << 16;
    /// Transitions the replay buffer holds (`replay_capacity`).
    pub const REPLAY: usize = 1 << 28;
    /// Units of a hidden layer (`critic_hidden`, `actor.hidden`, `actor.embed`).
    pub const WIDTH: usize = 1 << 11;
    /// Blocks of the flow actor (`actor.blocks`).
    pub const BLOCKS: usize = 1 << 10;
}
