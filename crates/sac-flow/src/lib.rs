#![doc = include_str!("../README.md")]

mod adam;
mod batched;
mod config;
mod critic;
mod device;
mod error;
mod flow;
mod gaussian;
mod replay;
mod sac;
mod squash;
mod team;

pub use adam::{Adam, clip_grad_norm};
pub use batched::{Builder, LayerNorm, Linear};
pub use config::{ActorConfig, FlowConfig, LinearInit, MemoryEstimate, SacConfig, TemperatureLoss, limits};
pub use critic::{QNet, TwinQ, polyak};
pub use device::{flush_denormals, keep_freed_memory, load_cuda, parse_device};
pub use error::{SacError, guarded};
pub use flow::FlowActor;
pub use gaussian::GaussianActor;
pub use replay::{Minibatch, ReplayBuffer};
pub use sac::{Policy, Sac, UpdateStats, stream_seed};
pub use squash::{EntropyUnits, Squash};
pub use team::Team;
