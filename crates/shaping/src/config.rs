//! Serde configuration of the shaping reward, tagged by `kind`, with the defaults of `docs/design.md`.

use serde::{Deserialize, Serialize};

use crate::{Alignment, Pessimistic, Shaping, ShapingError, SkewMatrix, StateIntrinsic, VectorField};

fn half() -> f32 {
    0.5
}
fn one() -> f32 {
    1.0
}
fn ten() -> f32 {
    10.0
}
fn tenth() -> f32 {
    0.1
}

/// One rotation plane of [`WConfig::Planes`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneConfig {
    /// First axis.
    pub i: usize,
    /// Second axis.
    pub j: usize,
    /// Weight of the plane (its sign sets the direction of rotation).
    #[serde(default = "one")]
    pub weight: f32,
}

/// How to build the skew-symmetric matrix `W`, tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WConfig {
    /// `[[0, I], [−I, 0]]`; in 2-D the paper's `[[0, 1], [−1, 0]]`. Needs even `d`.
    #[default]
    BlockSymplectic,
    /// One rotation plane `(i, j)`.
    Plane {
        /// First axis.
        i: usize,
        /// Second axis.
        j: usize,
        /// Weight of the plane.
        #[serde(default = "one")]
        weight: f32,
    },
    /// A weighted sum of rotation planes.
    Planes {
        /// The planes.
        planes: Vec<PlaneConfig>,
    },
    /// A random skew matrix from a seed.
    Random {
        /// The seed.
        seed: u64,
    },
    /// An explicit matrix, checked for skew-symmetry.
    Matrix {
        /// The rows of `W`.
        rows: Vec<Vec<f32>>,
    },
}

impl WConfig {
    /// Builds `W` for states of dimension `d`.
    pub fn build(&self, d: usize) -> Result<SkewMatrix, ShapingError> {
        let w = match self {
            Self::BlockSymplectic => SkewMatrix::block_symplectic(d),
            Self::Plane { i, j, weight } => SkewMatrix::plane(d, *i, *j, *weight),
            Self::Planes { planes } => {
                SkewMatrix::planes(d, &planes.iter().map(|p| (p.i, p.j, p.weight)).collect::<Vec<_>>())
            }
            Self::Random { seed } => SkewMatrix::random(d, *seed),
            Self::Matrix { rows } => SkewMatrix::from_rows(rows),
        }
        .map_err(|e| match e {
            ShapingError::InvalidField { field, expected, got } => {
                ShapingError::InvalidField { field: format!("w.{field}"), expected, got }
            }
            other => other,
        })?;
        if w.dim() != d {
            return Err(ShapingError::Dimension { w: w.dim(), oracle: d });
        }
        Ok(w)
    }
}

/// The shaping reward of a run, tagged by `kind`.
///
/// ```json
/// {"kind": "vector_field"}
/// {"kind": "vector_field", "k_rot": 3.0, "w": {"kind": "plane", "i": 0, "j": 1, "weight": -1.0}}
/// {"kind": "state_intrinsic", "lambda_unsafe": 10.0, "epsilon": 0.1}
/// {"kind": "pessimistic", "lambda": 1.0}
/// {"kind": "none"}
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapingConfig {
    /// The vector-field reward of paper Eq. (1).
    VectorField {
        /// Target level `U_mid` (default 0.5).
        #[serde(default = "half")]
        u_mid: f32,
        /// Weight of the alignment term (default 1).
        #[serde(default = "one")]
        k_align: f32,
        /// Weight of the rotational term (default 1).
        #[serde(default = "one")]
        k_rot: f32,
        /// The skew matrix (default block-symplectic, the paper's `W` in 2-D).
        #[serde(default)]
        w: WConfig,
        /// Use `−W`, reversing the orbit (default false).
        #[serde(default)]
        reverse: bool,
        /// `gradient` (the paper, default) or `potential_difference`.
        #[serde(default)]
        alignment: Alignment,
    },
    /// The state-intrinsic baseline `U(s') − λ·1{U(s') > U_mid + ε}`.
    StateIntrinsic {
        /// Target level `U_mid` (default 0.5).
        #[serde(default = "half")]
        u_mid: f32,
        /// Penalty for an unsafe next state (default 10).
        #[serde(default = "ten")]
        lambda_unsafe: f32,
        /// Unsafe margin above `U_mid` (default 0.1).
        #[serde(default = "tenth")]
        epsilon: f32,
    },
    /// The pessimistic penalty `−λ·U(s')`, which keeps a policy inside the data.
    Pessimistic {
        /// The penalty weight `λ` (default 1).
        #[serde(default = "one")]
        lambda: f32,
    },
    /// No shaping: `r' = 0`.
    None,
}

impl Default for ShapingConfig {
    fn default() -> Self {
        Self::vector_field()
    }
}

impl ShapingConfig {
    /// The paper's vector-field reward with the defaults of `docs/design.md`.
    pub fn vector_field() -> Self {
        Self::VectorField {
            u_mid: 0.5,
            k_align: 1.0,
            k_rot: 1.0,
            w: WConfig::default(),
            reverse: false,
            alignment: Alignment::Gradient,
        }
    }

    /// The state-intrinsic baseline with the defaults of `docs/design.md`.
    pub fn state_intrinsic() -> Self {
        Self::StateIntrinsic { u_mid: 0.5, lambda_unsafe: 10.0, epsilon: 0.1 }
    }

    /// The target level `U_mid`, if this reward has one.
    pub fn u_mid(&self) -> Option<f32> {
        match self {
            Self::VectorField { u_mid, .. } | Self::StateIntrinsic { u_mid, .. } => Some(*u_mid),
            Self::Pessimistic { .. } | Self::None => None,
        }
    }

    /// This reward with its target level set to `u_mid` (a reward without one is
    /// returned as it is): how a loop that learns `U` moves every design onto its
    /// own level.
    pub fn with_u_mid(self, level: f32) -> Self {
        match self {
            Self::VectorField { k_align, k_rot, w, reverse, alignment, .. } => {
                Self::VectorField { u_mid: level, k_align, k_rot, w, reverse, alignment }
            }
            Self::StateIntrinsic { lambda_unsafe, epsilon, .. } => {
                Self::StateIntrinsic { u_mid: level, lambda_unsafe, epsilon }
            }
            Self::Pessimistic { lambda } => Self::Pessimistic { lambda },
            Self::None => Self::None,
        }
    }

    /// Validates the configuration and builds the reward for states of dimension `d`.
    pub fn build(&self, d: usize) -> Result<Shaping, ShapingError> {
        Ok(match self {
            Self::VectorField { u_mid, k_align, k_rot, w, reverse, alignment } => {
                let w = w.build(d)?;
                let w = if *reverse { w.negated() } else { w };
                Shaping::VectorField(
                    VectorField::new(*u_mid, w)?.with_coefficients(*k_align, *k_rot)?.with_alignment(*alignment),
                )
            }
            Self::StateIntrinsic { u_mid, lambda_unsafe, epsilon } => Shaping::StateIntrinsic(
                StateIntrinsic { u_mid: *u_mid, lambda_unsafe: *lambda_unsafe, epsilon: *epsilon }.validated()?,
            ),
            Self::Pessimistic { lambda } => Shaping::Pessimistic(Pessimistic { lambda: *lambda }.validated()?),
            Self::None => Shaping::None,
        })
    }
}
