//! What can go wrong in a run: a bad configuration (named by its full field path),
//! a file that cannot be written, a diverging learner, or an error of one of the
//! crates the run wires together.

use std::path::PathBuf;

use boxworld::BoxWorldError;
use oracle::OracleError;
use sac_flow::SacError;
use shaping::ShapingError;

use crate::metrics::MetricsError;

/// A run configuration that cannot run, found before any work starts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct ConfigError {
    /// The full path of the field at fault, for example `train.n_envs`.
    pub field: String,
    /// What is wrong with it, and what was expected.
    pub problem: String,
}

impl ConfigError {
    /// `field` had `got` where `expected` was wanted.
    pub fn new(field: impl Into<String>, expected: impl std::fmt::Display, got: impl std::fmt::Display) -> Self {
        Self { field: field.into(), problem: format!("must be {expected}, got {got}") }
    }

    /// Prefixes the field path with `section` (`n_envs` → `train.n_envs`).
    pub(crate) fn within(section: &str, field: &str, expected: &str, got: &str) -> Self {
        let field = if field.is_empty() { section.to_string() } else { format!("{section}.{field}") };
        Self { field, problem: format!("must be {expected}, got {got}") }
    }

    /// An error of one section's crate, with an `InvalidField` placed inside the
    /// section (`n_envs` → `train.n_envs`).
    pub(crate) fn of<E: SectionError>(e: E) -> Self {
        match e.invalid_field() {
            Some((field, expected, got)) => Self::within(E::SECTION, field, expected, got),
            None => Self { field: E::SECTION.into(), problem: e.to_string() },
        }
    }
}

/// The error of a crate that reads one section of a run config, whose
/// `InvalidField { field, expected, got }` names a field within that section.
pub(crate) trait SectionError: std::fmt::Display {
    /// The section's name in a run config.
    const SECTION: &'static str;
    /// `(field, expected, got)` when the error is an `InvalidField`.
    fn invalid_field(&self) -> Option<(&str, &str, &str)>;
}

macro_rules! section_error {
    ($($error:ty => $section:literal),* $(,)?) => {$(
        impl SectionError for $error {
            const SECTION: &'static str = $section;
            fn invalid_field(&self) -> Option<(&str, &str, &str)> {
                match self {
                    Self::InvalidField { field, expected, got } => Some((&**field, &**expected, &**got)),
                    _ => None,
                }
            }
        }
    )*};
}

section_error!(OracleError => "oracle", ShapingError => "shaping", BoxWorldError => "env", SacError => "learner");

/// Anything that stopped a run, with its cause.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The configuration cannot run.
    #[error("invalid run config: {0}")]
    Config(ConfigError),
    /// A file or folder could not be read or written.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error (part of the message, not a `source()`).
        error: std::io::Error,
    },
    /// Runs that cannot be trained as one batch.
    #[error("cannot train these runs as one batch: {0}")]
    Batch(String),
    /// The learner's losses stopped being finite numbers.
    #[error(
        "training diverged at update {updates}: the {quantity} is {value}. Lower the reward's scale (shaping.k_align, shaping.k_rot) or the learning rates (learner.critic_lr, learner.actor_lr, learner.alpha_lr)"
    )]
    Diverged {
        /// Updates done when it was noticed.
        updates: u64,
        /// Which statistic (`critic loss`, `actor loss`, …).
        quantity: &'static str,
        /// Its value.
        value: f64,
    },
    /// A config file could not be read or is not a run config.
    #[error("{}: {problem}", path.display())]
    ConfigFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: String,
    },
    /// A run could not be continued from its checkpoint.
    #[error("--resume {}: {problem}", dir.display())]
    Resume {
        /// The run's directory.
        dir: PathBuf,
        /// Why not.
        problem: String,
    },
    /// A file a finished run wrote that does not read back as written.
    #[error("{}: {problem}", path.display())]
    RunFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it (line and field where there is one).
        problem: String,
    },
    /// A frontier loop stopped (`Ctrl-C`) during a round: the finished rounds
    /// are kept, the round in progress is not.
    #[error(
        "{}: stopped during round {round}; {}, and --resume continues from round {round}",
        dir.display(),
        if *round == 0 { "no round had finished".to_string() } else { format!("rounds 0 to {} are kept", round - 1) }
    )]
    LoopStopped {
        /// The loop's directory.
        dir: PathBuf,
        /// The round that was given up.
        round: usize,
    },
    /// A checkpoint folder that is not whole: a file missing, cut short or changed.
    #[error("checkpoint {}: {problem}; it cannot be continued (--force starts the run over)", dir.display())]
    Checkpoint {
        /// The checkpoint folder.
        dir: PathBuf,
        /// What is wrong, naming the file.
        problem: String,
    },
    /// The uncertainty oracle.
    #[error(transparent)]
    Oracle(#[from] OracleError),
    /// The shaping reward.
    #[error(transparent)]
    Shaping(#[from] ShapingError),
    /// The box world.
    #[error(transparent)]
    Env(#[from] BoxWorldError),
    /// A dataset of transitions.
    #[error(transparent)]
    Dataset(#[from] boxworld::DatasetError),
    /// The learner.
    #[error(transparent)]
    Learner(#[from] SacError),
    /// The metrics.
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    /// The Rerun recording or viewer.
    #[error("Rerun: {0}")]
    Record(String),
    /// A PNG figure.
    #[error("drawing a figure: {0}")]
    Figure(String),
    /// A JSON file.
    #[error("JSON: {0}")]
    Json(serde_json::Error),
}

// The causes below are part of the message, not a `source()` as well, so that a
// report of the whole chain (anyhow's `Caused by:`) does not say each one twice.
impl From<ConfigError> for RunError {
    fn from(e: ConfigError) -> Self {
        Self::Config(e)
    }
}

impl From<serde_json::Error> for RunError {
    fn from(e: serde_json::Error) -> Self {
        Self::Json(e)
    }
}

impl From<metrics::files::FileError> for RunError {
    fn from(e: metrics::files::FileError) -> Self {
        Self::Io { path: e.path, error: e.source }
    }
}

impl From<rerun::RecordingStreamError> for RunError {
    fn from(e: rerun::RecordingStreamError) -> Self {
        Self::Record(e.to_string())
    }
}

impl RunError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { path: path.into(), error: source }
    }
}
