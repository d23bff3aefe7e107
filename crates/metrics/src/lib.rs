#![doc = include_str!("../README.md")]

mod claims;
pub mod episode;
pub mod files;
mod scenario;
pub mod stats;
pub mod summary;
pub mod surface;
pub mod table;

pub use claims::{BASELINE, Claim, Test, VECTOR_FIELD, design_order};
pub use episode::{EpisodeMetrics, Metrics, MetricsConfig, MetricsError, Summary, summarize};
pub use scenario::{Scenario, UnknownScenario};
pub use summary::{Dynamics, Interrupted, OnBothDynamics, Policy, RunSummary, SummaryError, SummaryFile};
pub use surface::{SurfaceConfig, SurfaceEpisode, SurfaceMetrics, SurfaceSummary};
pub use table::{Direction, METRICS, Metric, Unit};
