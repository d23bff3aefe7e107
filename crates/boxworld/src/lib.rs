//! The continuous box world of the paper's appendix, as a batch of `N` environments
//! stepped in parallel (`docs/design.md`).
//!
//! State `s ∈ [0, 1]²`; actions clipped to `[−0.1, 0.1]²`; `s' = clip(s + a + n)` with
//! `n ~ N(0, 0.01² I)` in the simulator, plus `κ·(U(s)/A_max)·ξ` in the "real"
//! dynamics; a pure-exploration task (no base reward) or a goal-directed one (goal
//! disc, progress reward, +20 and termination on reaching it); horizon 60, reported
//! as `truncated`. Each step reports the base reward and the shaping reward (from
//! the `shaping` crate and the batch's oracle) separately and summed. Every
//! environment owns an RNG seeded from `(seed, index)`, so a batch gives the same
//! numbers on any number of threads. The crate knows nothing of learning.
//!
//! ```
//! use boxworld::{Batch, BoxWorldConfig, TaskConfig};
//! use oracle::OracleConfig;
//! use shaping::ShapingConfig;
//!
//! let config = BoxWorldConfig { task: TaskConfig::goal_directed(), ..Default::default() };
//! let oracle = OracleConfig::goal_directed().build().unwrap();
//! let reward = ShapingConfig::vector_field().build(2).unwrap();
//! let mut batch = Batch::new(config, oracle, reward, 8, 42).unwrap();
//! let actions = vec![0.1_f32; 2 * batch.len()]; // straight towards the goal
//! for _ in 0..60 {
//!     batch.step(&actions).unwrap();
//! }
//! // Bad input is an error, never a panic or a silent repair.
//! assert!(batch.step(&vec![f32::NAN; 16]).is_err());
//! ```

mod batch;
mod config;
mod error;
mod noise;

pub use batch::{Batch, BatchState, ENV_CHUNK, EpisodeStats};
pub use config::{BootstrapAtHorizon, BoxWorldConfig, Dynamics, MonitorConfig, TaskConfig, TimeEmbedding};
pub use error::BoxWorldError;

#[cfg(test)]
mod tests;
