//! Soft Actor-Critic with a normalizing-flow actor, on `tch` (libtorch 2.13).
//!
//! The learner of the paper (paper Table 1; `docs/design.md`, "The learner"): a normalizing-flow policy (shared
//! state encoder; per block a PLU invertible linear layer and an affine coupling
//! whose conditioners use LeakyReLU and LayerNorm with a zero-initialised last
//! layer; tanh squash with the exact log-determinant, `log π` measured over the
//! normalised or the scaled action), or a CleanRL tanh-Gaussian
//! policy; twin critics with Polyak-averaged targets; automatic temperature; a
//! replay buffer that keeps `terminated` and `truncated` apart; atomic safetensors
//! checkpoints. It knows nothing of the box world: only observation and action
//! sizes and batches of numbers. `SacConfig::paper()` is Table 1.
//!
//! ```no_run
//! use sac_flow::{ReplayBuffer, Sac, SacConfig};
//!
//! let mut sac = Sac::new(SacConfig::paper(), 2, 2, tch::Device::Cpu).unwrap();
//! let mut replay = ReplayBuffer::new(1_000_000, 2, 2, 0).unwrap();
//! replay.push_batch(&[0.1, 0.1], &[0.05, 0.0], &[1.0], &[0.15, 0.1], &[false], &[false]).unwrap();
//! let batch = replay.sample(256, tch::Device::Cpu).unwrap();
//! let stats = sac.update(&batch);
//! let actions = sac.act(&[0.1, 0.1], true).unwrap();
//! # let _ = (stats, actions);
//! ```

mod adam;
mod config;
mod critic;
mod device;
mod error;
mod flow;
mod gaussian;
mod replay;
mod sac;
mod squash;

pub use adam::Adam;
pub use config::{ActorConfig, FlowConfig, LinearInit, SacConfig, TemperatureLoss};
pub use critic::{QNet, TwinQ, polyak};
pub use device::{flush_denormals, parse_device};
pub use error::SacError;
pub use flow::FlowActor;
pub use gaussian::GaussianActor;
pub use replay::{Minibatch, ReplayBuffer};
pub use sac::{Policy, Sac, UpdateStats, stream_seed};
pub use squash::{EntropyUnits, Squash};
