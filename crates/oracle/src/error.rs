//! Errors of the oracle crate: every variant names the field or argument at fault.

/// What went wrong while building, validating or querying an oracle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OracleError {
    /// A configuration or constructor field had a bad value.
    #[error("invalid oracle field `{field}`: expected {expected}, got {got}")]
    InvalidField {
        /// Path of the field, e.g. `bumps[1].sigma`.
        field: String,
        /// What a valid value looks like.
        expected: String,
        /// What was given.
        got: String,
    },
    /// A buffer handed to a batched call had the wrong length.
    #[error("buffer `{argument}` has length {got}, expected {expected}")]
    BufferLength {
        /// Name of the argument.
        argument: &'static str,
        /// Required length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// An operation needs a particular state dimension.
    #[error("{operation} needs a {expected}-dimensional oracle, this one is {got}-dimensional")]
    Dimension {
        /// The operation that was asked for.
        operation: &'static str,
        /// The dimension it needs.
        expected: usize,
        /// The oracle's dimension.
        got: usize,
    },
    /// The level set `U = u_mid` has no point in the searched box.
    #[error("the level set U = {u_mid} is empty in the box searched; choose a u_mid inside the range of U")]
    EmptyLevelSet {
        /// The level searched for.
        u_mid: f32,
    },
    /// Assumption 1 fails: the gradient nearly vanishes on the level set.
    #[error(
        "u_mid = {u_mid} is not a regular value: min ||grad U|| on the level set is {min_grad_norm:.3e} at {at:?}, below g0 = {g0:.3e}"
    )]
    NotRegular {
        /// The level checked.
        u_mid: f32,
        /// Smallest gradient norm found on the level set.
        min_grad_norm: f32,
        /// Where it was found.
        at: Vec<f32>,
        /// The required lower bound.
        g0: f32,
    },
}

impl OracleError {
    pub(crate) fn field(field: impl Into<String>, expected: impl Into<String>, got: impl std::fmt::Display) -> Self {
        Self::InvalidField { field: field.into(), expected: expected.into(), got: got.to_string() }
    }
}

/// Checks that a batched buffer has the length the call needs.
pub fn check_len(argument: &'static str, got: usize, expected: usize) -> Result<(), OracleError> {
    if got == expected { Ok(()) } else { Err(OracleError::BufferLength { argument, expected, got }) }
}
