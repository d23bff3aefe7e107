//! Errors of the shaping crate: every variant names the field or argument at fault.

use oracle::OracleError;

/// What went wrong while building or applying a shaping reward.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapingError {
    /// A configuration or constructor field had a bad value.
    #[error("invalid shaping field `{field}`: expected {expected}, got {got}")]
    InvalidField {
        /// Path of the field, e.g. `w.i`.
        field: String,
        /// What a valid value looks like.
        expected: String,
        /// What was given.
        got: String,
    },
    /// The matrix `W` is not skew-symmetric.
    #[error("`w` must be skew-symmetric (W = −Wᵀ): w[{i}][{j}] = {wij} but w[{j}][{i}] = {wji}")]
    NotSkew {
        /// Row of the offending entry.
        i: usize,
        /// Column of the offending entry.
        j: usize,
        /// `W[i][j]`.
        wij: f32,
        /// `W[j][i]`.
        wji: f32,
    },
    /// `W` and the oracle disagree on the state dimension.
    #[error("`w` is {w}×{w} but the oracle is {oracle}-dimensional")]
    Dimension {
        /// Size of `W`.
        w: usize,
        /// Dimension of the oracle.
        oracle: usize,
    },
    /// A batched buffer had the wrong length, or another oracle-side problem.
    #[error(transparent)]
    Oracle(#[from] OracleError),
}

impl ShapingError {
    pub(crate) fn field(field: impl Into<String>, expected: impl Into<String>, got: impl std::fmt::Display) -> Self {
        Self::InvalidField { field: field.into(), expected: expected.into(), got: got.to_string() }
    }
}
