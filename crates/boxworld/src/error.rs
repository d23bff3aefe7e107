//! Errors of the box world: every variant says which field, argument or action was wrong.

use oracle::OracleError;
use shaping::ShapingError;

/// What went wrong while building or stepping a batch.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoxWorldError {
    /// A configuration field had a bad value.
    #[error("invalid box-world field `{field}`: expected {expected}, got {got}")]
    InvalidField {
        /// Path of the field, e.g. `task.radius`.
        field: String,
        /// What a valid value looks like.
        expected: String,
        /// What was given.
        got: String,
    },
    /// An action was NaN or infinite; nothing was stepped.
    #[error(
        "action of environment {env}, component {component}, is {value}: actions must be finite (they are clipped to the action limit, never repaired)"
    )]
    InvalidAction {
        /// Index of the environment.
        env: usize,
        /// The axis (0 for x, 1 for y, …).
        component: usize,
        /// The value given.
        value: f32,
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
    /// The oracle's dimension is not the world's.
    #[error("the box world is {world}-dimensional (its `dim`), the oracle is {oracle}-dimensional")]
    OracleDimension {
        /// The oracle's dimension.
        oracle: usize,
        /// The world's `dim`.
        world: usize,
    },
    /// Building the shaping reward failed.
    #[error(transparent)]
    Shaping(#[from] ShapingError),
    /// Building the oracle failed.
    #[error(transparent)]
    Oracle(#[from] OracleError),
}

impl BoxWorldError {
    pub(crate) fn field(field: impl Into<String>, expected: impl Into<String>, got: impl std::fmt::Debug) -> Self {
        Self::InvalidField { field: field.into(), expected: expected.into(), got: format!("{got:?}") }
    }
}

pub(crate) fn check_len(argument: &'static str, got: usize, expected: usize) -> Result<(), BoxWorldError> {
    if got == expected { Ok(()) } else { Err(BoxWorldError::BufferLength { argument, expected, got }) }
}
