//! An oracle tabulated on a grid: any `U` that is expensive to evaluate (a neural
//! ensemble's disagreement, say) sampled once on a regular 2-D grid and then read
//! by bicubic (Catmull–Rom) interpolation, which passes through every sample and
//! has a continuous gradient, in closed form. A query costs sixteen samples and no
//! allocation, whatever produced the table.

use glam::Vec2;

use crate::{Oracle, OracleError};

/// `U` sampled at `(nx + 1) × (ny + 1)` points of the box `[lo, hi]` and
/// interpolated between them. Outside the box the nearest edge's values continue.
#[derive(Debug, Clone, PartialEq)]
pub struct GridOracle {
    lo: Vec2,
    hi: Vec2,
    /// Cells per axis.
    cells: [usize; 2],
    /// Row-major samples, `values[j·(nx + 1) + i]` at `lo + (i·hx, j·hy)`.
    values: Vec<f32>,
    scale: f32,
}

/// Catmull–Rom weights of the four samples around `t ∈ [0, 1]`, and their
/// derivatives in `t`.
fn weights(t: f32) -> ([f32; 4], [f32; 4]) {
    let (t2, t3) = (t * t, t * t * t);
    let w = [
        0.5 * (-t3 + 2.0 * t2 - t),
        0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
        0.5 * (-3.0 * t3 + 4.0 * t2 + t),
        0.5 * (t3 - t2),
    ];
    let dw = [
        0.5 * (-3.0 * t2 + 4.0 * t - 1.0),
        0.5 * (9.0 * t2 - 10.0 * t),
        0.5 * (-9.0 * t2 + 8.0 * t + 1.0),
        0.5 * (3.0 * t2 - 2.0 * t),
    ];
    (w, dw)
}

impl GridOracle {
    /// Samples `f` at the `(cells + 1)²` grid points of `[lo, hi]` (at least 3
    /// cells per axis).
    pub fn sample(lo: [f32; 2], hi: [f32; 2], cells: [usize; 2], f: impl Fn(Vec2) -> f32) -> Result<Self, OracleError> {
        let (lo, hi) = (Vec2::from_array(lo), Vec2::from_array(hi));
        for (i, axis) in ["x", "y"].into_iter().enumerate() {
            if !(lo[i].is_finite() && hi[i].is_finite() && lo[i] < hi[i]) {
                return Err(OracleError::field(
                    format!("hi.{axis}"),
                    format!("a finite number above lo.{axis} = {}", lo[i]),
                    hi[i],
                ));
            }
            if !(3..=4096).contains(&cells[i]) {
                return Err(OracleError::field(format!("cells.{axis}"), "3 to 4096", cells[i]));
            }
        }
        let step = (hi - lo) / Vec2::new(cells[0] as f32, cells[1] as f32);
        let mut values = Vec::with_capacity((cells[0] + 1) * (cells[1] + 1));
        for j in 0..=cells[1] {
            for i in 0..=cells[0] {
                let v = f(lo + step * Vec2::new(i as f32, j as f32));
                if !v.is_finite() {
                    return Err(OracleError::field(format!("values[{i}, {j}]"), "a finite value of U", v));
                }
                values.push(v);
            }
        }
        let scale = values.iter().fold(0.0_f32, |m, v| m.max(v.abs()));
        Ok(Self { lo, hi, cells, values, scale: if scale > 0.0 { scale } else { 1.0 } })
    }

    fn at(&self, i: isize, j: isize) -> f32 {
        let i = i.clamp(0, self.cells[0] as isize) as usize;
        let j = j.clamp(0, self.cells[1] as isize) as usize;
        self.values[j * (self.cells[0] + 1) + i]
    }

    fn evaluate(&self, s: Vec2) -> (f32, Vec2) {
        let n = Vec2::new(self.cells[0] as f32, self.cells[1] as f32);
        let step = (self.hi - self.lo) / n;
        // Clamped into the box: outside it the edge continues, with zero slope across.
        let g = ((s.clamp(self.lo, self.hi) - self.lo) / step).min(n - 1e-4);
        let (ci, cj) = (g.x.floor(), g.y.floor());
        let (tx, ty) = (g.x - ci, g.y - cj);
        let ((wx, dwx), (wy, dwy)) = (weights(tx), weights(ty));
        let (mut u, mut ux, mut uy) = (0.0, 0.0, 0.0);
        for (b, (wyb, dwyb)) in wy.iter().zip(&dwy).enumerate() {
            let j = cj as isize - 1 + b as isize;
            let (mut row, mut drow) = (0.0, 0.0);
            for (a, (wxa, dwxa)) in wx.iter().zip(&dwx).enumerate() {
                let v = self.at(ci as isize - 1 + a as isize, j);
                row += wxa * v;
                drow += dwxa * v;
            }
            u += wyb * row;
            ux += wyb * drow;
            uy += dwyb * row;
        }
        let inside = |x: f32, lo: f32, hi: f32| if (lo..=hi).contains(&x) { 1.0 } else { 0.0 };
        (u, Vec2::new(ux / step.x * inside(s.x, self.lo.x, self.hi.x), uy / step.y * inside(s.y, self.lo.y, self.hi.y)))
    }
}

impl Oracle for GridOracle {
    fn dim(&self) -> usize {
        2
    }

    fn value(&self, s: &[f32]) -> f32 {
        self.evaluate(Vec2::new(s[0], s[1])).0
    }

    fn value_grad(&self, s: &[f32], grad: &mut [f32]) -> f32 {
        let (u, g) = self.evaluate(Vec2::new(s[0], s[1]));
        grad.copy_from_slice(&g.to_array());
        u
    }

    fn value_grad_2d(&self, s: Vec2) -> (f32, Vec2) {
        self.evaluate(s)
    }

    /// The largest `|U|` sampled.
    fn scale(&self) -> f32 {
        self.scale
    }
}
