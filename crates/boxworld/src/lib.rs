#![doc = include_str!("../README.md")]

mod batch;
mod behaviour;
mod config;
mod dataset;
mod drift;
mod error;
mod kernel;
mod noise;
mod rng;

pub use batch::{Batch, BatchState, ENV_CHUNK, EpisodeStats};
pub use behaviour::{Rect, RegionWalk};
pub use config::{
    BootstrapAtHorizon, BoxWorldConfig, Dynamics, MAX_DIM, MAX_HORIZON, MonitorConfig, Rotation, TaskConfig,
    TimeEmbedding,
};
pub use dataset::{DatasetError, Transitions};
pub use drift::Drift;
pub use error::BoxWorldError;
pub use kernel::Kernel;
pub use rng::RngState;

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_dim;
