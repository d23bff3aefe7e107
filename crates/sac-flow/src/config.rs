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

/// Upper bounds on the learner's sizes, far above any sensible run, so that a
/// typo fails with an error naming the field instead of an allocation abort.
pub mod limits {
    /// Transitions in one gradient update (`batch_size`).
    pub const BATCH: usize = 1 << 20;
    /// Transitions the replay buffer holds (`replay_capacity`).
    pub const REPLAY: usize = 1 << 28;
    /// Units of a hidden layer (`critic_hidden`, `actor.hidden`, `actor.embed`).
    pub const WIDTH: usize = 1 << 14;
    /// Blocks of the flow actor (`actor.blocks`).
    pub const BLOCKS: usize = 1 << 10;
}
