//! The paper's experiments: the one place that wires oracle, shaping, box world and
//! learner together (`docs/design.md`).
//!
//! - [`metrics`]: the evaluation metrics of `docs/design.md`, the scenarios and the
//!   run summary (the `frontier-metrics` crate, re-exported), defined once for
//!   training curves, evaluation, summaries, figures and `cargo xtask results`;
//! - [`config`]: the aggregate run config, checked as a whole before any work;
//! - [`error`]: what can stop a run;
//! - [`train`]: the training driver, the experiment built once from its config,
//!   frozen-policy evaluation and checkpoints;
//! - [`output`]: the run directory and its one atomic writer, the PNG figures and
//!   the Rerun recording;
//! - [`run`]: one run end to end into its directory (what `cargo xtask reproduce`
//!   does per design and seed);
//! - [`frontier`]: the deploy → collect → retrain loop on a learned simulator and
//!   oracle, with its own recording;
//! - [`surface`]: the scenario beyond the plane, a level set that is a sphere:
//!   deployments of frozen policies (cycling or drawing rotation planes) judged on it;
//! - [`cli`]: what the two binaries share: the designs of a profile's folder, the
//!   common arguments, their checks and how a finished run moves into place.
//!
//! ```
//! use experiments::metrics::{Metrics, MetricsConfig};
//! use glam::Vec2;
//! use oracle::OracleConfig;
//! use shaping::SkewMatrix;
//!
//! let u = OracleConfig::pure_exploration().build().unwrap();
//! let m = Metrics::new(&u, 0.5, &SkewMatrix::planar(), MetricsConfig::default()).unwrap();
//! // One lap around the level set, 30 steps counter-clockwise (0.03 a step).
//! let r = 0.12 * (2.0 * 2.0_f32.ln()).sqrt();
//! let lap: Vec<Vec2> = (0..=30).map(|k| Vec2::splat(0.5) + Vec2::from_angle(k as f32 / 30.0 * std::f32::consts::TAU) * r).collect();
//! let e = m.episode(&lap, false);
//! assert!(e.coverage > 0.99 && e.parking_index == Some(0.0) && e.unsafe_rate == 0.0);
//! ```

pub mod cli;
pub mod config;
pub mod error;
pub mod frontier;
pub use ::metrics;
pub mod output;
pub mod run;
pub mod surface;
pub mod theory;
pub mod train;
