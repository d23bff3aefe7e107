//! Skew-symmetric matrices `W = −Wᵀ`: the rotational flow `W∇U` is tangent to every
//! level set because `⟨∇U, W∇U⟩ = 0`.

use glam::Vec2;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::ShapingError;

/// A skew-symmetric `d × d` matrix, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct SkewMatrix {
    d: usize,
    entries: Vec<f32>,
}

impl SkewMatrix {
    /// The paper's 2-D default `[[0, 1], [−1, 0]]`: `W∇U` turns the gradient by −90°,
    /// so the flow runs counter-clockwise around a bump (a maximum of `U`).
    pub fn planar() -> Self {
        Self { d: 2, entries: vec![0.0, 1.0, -1.0, 0.0] }
    }

    /// The zero matrix of size `d` (no rotation).
    pub fn zeros(d: usize) -> Self {
        Self { d, entries: vec![0.0; d * d] }
    }

    /// One rotation plane: `W[i][j] = weight`, `W[j][i] = −weight`, zero elsewhere.
    pub fn plane(d: usize, i: usize, j: usize, weight: f32) -> Result<Self, ShapingError> {
        Self::planes(d, &[(i, j, weight)])
    }

    /// A weighted sum of rotation planes `Σ_k w_k (e_i e_jᵀ − e_j e_iᵀ)`.
    pub fn planes(d: usize, planes: &[(usize, usize, f32)]) -> Result<Self, ShapingError> {
        check_dim(d)?;
        let mut w = Self::zeros(d);
        for (k, &(i, j, weight)) in planes.iter().enumerate() {
            if i >= d || j >= d || i == j {
                return Err(ShapingError::field(
                    format!("planes[{k}]"),
                    format!("two different axes below d = {d}"),
                    format!("({i}, {j})"),
                ));
            }
            if !weight.is_finite() {
                return Err(ShapingError::field(format!("planes[{k}].weight"), "a finite number", weight));
            }
            w.entries[i * d + j] += weight;
            w.entries[j * d + i] -= weight;
        }
        Ok(w)
    }

    /// The block-symplectic matrix `[[0, I], [−I, 0]]` for even `d`; in 2-D it is
    /// [`SkewMatrix::planar`].
    pub fn block_symplectic(d: usize) -> Result<Self, ShapingError> {
        if d == 0 || !d.is_multiple_of(2) {
            return Err(ShapingError::field("d", "an even dimension for the block-symplectic matrix", d));
        }
        let k = d / 2;
        let planes: Vec<_> = (0..k).map(|i| (i, i + k, 1.0)).collect();
        Self::planes(d, &planes)
    }

    /// A random skew matrix: entries above the diagonal uniform in `[−1, 1]` from
    /// `seed`, mirrored with opposite sign below.
    pub fn random(d: usize, seed: u64) -> Result<Self, ShapingError> {
        check_dim(d)?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut w = Self::zeros(d);
        for i in 0..d {
            for j in i + 1..d {
                let x: f32 = rng.random_range(-1.0..=1.0);
                w.entries[i * d + j] = x;
                w.entries[j * d + i] = -x;
            }
        }
        Ok(w)
    }

    /// A matrix given by its rows; rejected unless `W = −Wᵀ` (to a relative 1e-6).
    pub fn from_rows(rows: &[Vec<f32>]) -> Result<Self, ShapingError> {
        let d = rows.len();
        check_dim(d)?;
        let mut entries = Vec::with_capacity(d * d);
        for (i, row) in rows.iter().enumerate() {
            if row.len() != d {
                return Err(ShapingError::field(
                    format!("rows[{i}]"),
                    format!("{d} entries (a square matrix)"),
                    row.len(),
                ));
            }
            if let Some((j, x)) = row.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(ShapingError::field(format!("rows[{i}][{j}]"), "a finite number", x));
            }
            entries.extend_from_slice(row);
        }
        let scale = entries.iter().fold(1.0_f32, |m, x| m.max(x.abs()));
        for i in 0..d {
            for j in i..d {
                let (wij, wji) = (entries[i * d + j], entries[j * d + i]);
                if (wij + wji).abs() > 1e-6 * scale {
                    return Err(ShapingError::NotSkew { i, j, wij, wji });
                }
            }
        }
        Ok(Self { d, entries })
    }

    /// The rotation in the plane spanned by orthonormal `u`, `v`: `W = u vᵀ − v uᵀ`
    /// (a unit bivector; for `u = e_0`, `v = e_1` in 2-D it is [`SkewMatrix::planar`]).
    /// `u` and `v` must have one length and be orthonormal to 1e-4.
    pub fn from_plane(u: &[f32], v: &[f32]) -> Result<Self, ShapingError> {
        check_plane(u, v)?;
        let d = u.len();
        let mut w = Self::zeros(d);
        for i in 0..d {
            for j in 0..d {
                w.entries[i * d + j] = u[i] * v[j] - v[i] * u[j];
            }
        }
        Ok(w)
    }

    /// `−W`, which reverses the direction of the orbit.
    pub fn negated(&self) -> Self {
        Self { d: self.d, entries: self.entries.iter().map(|x| -x).collect() }
    }

    /// The dimension `d`.
    pub fn dim(&self) -> usize {
        self.d
    }

    /// The entries, row-major.
    pub fn as_slice(&self) -> &[f32] {
        &self.entries
    }

    /// `W[i][j]`.
    pub fn get(&self, i: usize, j: usize) -> f32 {
        self.entries[i * self.d + j]
    }

    /// `out = W·g`.
    pub fn apply(&self, g: &[f32], out: &mut [f32]) {
        debug_assert!(g.len() == self.d && out.len() == self.d);
        for (row, o) in self.entries.chunks_exact(self.d).zip(out.iter_mut()) {
            *o = row.iter().zip(g).map(|(w, x)| w * x).sum();
        }
    }

    /// `⟨W·g, v⟩` without a temporary.
    pub fn bilinear(&self, g: &[f32], v: &[f32]) -> f32 {
        self.entries
            .chunks_exact(self.d)
            .zip(v)
            .map(|(row, vi)| vi * row.iter().zip(g).map(|(w, x)| w * x).sum::<f32>())
            .sum()
    }

    /// `W·g` in 2-D, where a skew matrix is `[[0, w], [−w, 0]]`.
    #[inline(always)]
    pub fn apply_2d(&self, g: Vec2) -> Vec2 {
        debug_assert_eq!(self.d, 2);
        let w = self.entries[1];
        Vec2::new(w * g.y, -w * g.x)
    }
}

/// `⟨W·g, x⟩` for the plane rotation `W = u vᵀ − v uᵀ` of [`SkewMatrix::from_plane`],
/// as `(u·x)(v·g) − (v·x)(u·g)`: four dot products, no matrix.
#[inline]
pub fn plane_bilinear(u: &[f32], v: &[f32], g: &[f32], x: &[f32]) -> f32 {
    let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f32>();
    dot(u, x) * dot(v, g) - dot(v, x) * dot(u, g)
}

/// Checks that `u` and `v` are an orthonormal pair of one dimension (to 1e-4).
pub fn check_plane(u: &[f32], v: &[f32]) -> Result<(), ShapingError> {
    if v.len() != u.len() {
        return Err(ShapingError::field("v", format!("{} entries, as many as u", u.len()), v.len()));
    }
    check_dim(u.len())?;
    for (name, x) in [("u", u), ("v", v)] {
        if let Some(k) = x.iter().position(|c| !c.is_finite()) {
            return Err(ShapingError::field(format!("{name}[{k}]"), "a finite number", x[k]));
        }
    }
    let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f32>();
    for (name, value, want) in [("|u|²", dot(u, u), 1.0), ("|v|²", dot(v, v), 1.0), ("u·v", dot(u, v), 0.0)] {
        if (value - want).abs() > 1e-4 {
            return Err(ShapingError::field(
                name,
                format!("{want} (u and v orthonormal, spanning the rotation plane)"),
                value,
            ));
        }
    }
    Ok(())
}

fn check_dim(d: usize) -> Result<(), ShapingError> {
    if d == 0 { Err(ShapingError::field("d", "a dimension of at least 1", d)) } else { Ok(()) }
}
