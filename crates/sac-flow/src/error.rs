//! Errors of the learner: each names the field, argument or file at fault.

use std::path::PathBuf;

/// What went wrong in the learner.
#[derive(Debug, thiserror::Error)]
pub enum SacError {
    /// A configuration field had a bad value.
    #[error("invalid learner field `{field}`: expected {expected}, got {got}")]
    InvalidField {
        /// Name of the field.
        field: String,
        /// What a valid value looks like.
        expected: String,
        /// What was given.
        got: String,
    },
    /// A buffer had the wrong length.
    #[error("buffer `{argument}` has length {got}, expected {expected}")]
    BufferLength {
        /// Name of the argument.
        argument: &'static str,
        /// Required length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A value handed to the learner was NaN or infinite.
    #[error("`{argument}[{index}]` is {value}: the learner only accepts finite numbers")]
    NonFinite {
        /// Name of the argument.
        argument: &'static str,
        /// Position of the bad value.
        index: usize,
        /// The value.
        value: f32,
    },
    /// Sampling from a replay buffer that holds fewer transitions than needed.
    #[error("the replay buffer holds {len} transitions, cannot sample a batch (need at least 1)")]
    EmptyBuffer {
        /// Transitions held.
        len: usize,
    },
    /// A checkpoint could not be written or read.
    #[error("checkpoint file {path}: {problem}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What was wrong with it.
        problem: String,
    },
    /// An error from libtorch.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

impl SacError {
    pub(crate) fn field(field: impl Into<String>, expected: impl Into<String>, got: impl std::fmt::Debug) -> Self {
        Self::InvalidField { field: field.into(), expected: expected.into(), got: format!("{got:?}") }
    }
}

pub(crate) fn check_len(argument: &'static str, got: usize, expected: usize) -> Result<(), SacError> {
    if got == expected { Ok(()) } else { Err(SacError::BufferLength { argument, expected, got }) }
}

pub(crate) fn check_finite(argument: &'static str, values: &[f32]) -> Result<(), SacError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(SacError::NonFinite { argument, index, value: values[index] }),
        None => Ok(()),
    }
}

/// Runs `f`, returning a panic inside libtorch's bindings as [`SacError::Torch`]
/// (with `what` was being done): tch's methods without the `f_` prefix unwrap
/// libtorch's errors (an allocation that fails, for one), and a config must
/// never make the learner panic. The learner that panicked should not be used
/// again.
pub fn guarded<T>(what: &str, f: impl FnOnce() -> Result<T, SacError>) -> Result<T, SacError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|payload| {
        let message = payload
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| payload.downcast_ref::<&str>().map(|s| (*s).to_string()))
            .unwrap_or_else(|| "a panic without a message".into());
        Err(SacError::Torch(tch::TchError::Torch(format!("{what}: {message}"))))
    })
}
