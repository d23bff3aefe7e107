//! The paper's experiments: the one place that wires oracle, shaping, box world and
//! learner together (`docs/design.md`).
//!
//! - [`metrics`]: the evaluation metrics of `docs/design.md`, the scenarios and the
//!   run summary (the `frontier-metrics` crate, re-exported), defined once for
//!   training curves, evaluation, summaries, figures and `cargo xtask results`;
//! - [`config`]: the aggregate run config, checked as a whole before any work;
//! - [`error`]: what can stop a run;
//! - [`train`]: the training driver and frozen-policy evaluation;
//! - [`scene`], [`figures`], [`record`]: the static picture of a run, drawn as PNG
//!   figures (plotters) and as a Rerun recording;
//! - [`rundir`]: a run directory's layout and the one atomic writer;
//! - [`cli`]: what the binaries share: the designs of a profile's folder, their
//!   argument checks and how they move a finished run into place;
//! - [`run`]: one run end to end into its directory (what `cargo xtask reproduce`
//!   does per design and seed);
//! - [`frontier`]: the deploy → collect → retrain loop on a learned simulator and
//!   oracle.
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

pub mod checkpoint;
pub mod cli;
pub mod config;
pub mod error;
pub mod figures;
pub mod frontier;
pub use ::metrics;
pub mod record;
pub mod run;
pub mod rundir;
pub mod scene;
pub mod train;
