//! A state-dependent drift added to every step of the box world: the structured
//! part of a "real" world that the simulator does not know, or a simulator's
//! correction for it learned from data.
//!
//! `s' = clip(s + clip(a) + d(s) + σn [+ …])`, with `d` tabulated on a regular grid
//! over the box and read by bicubic interpolation (one [`oracle::GridOracle`] per
//! component), so any field, however it was obtained, costs the same per step.

use glam::Vec2;
use oracle::{GridOracle, Oracle};

use crate::BoxWorldError;

/// A drift field `d(s)` over `[0, 1]²` (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Drift {
    x: GridOracle,
    y: GridOracle,
    max_norm: f32,
}

impl Drift {
    /// Samples `f` at the `(cells + 1)²` points of a grid over the box (at least 3
    /// cells) and interpolates between them.
    pub fn sample(cells: usize, f: impl Fn(Vec2) -> Vec2) -> Result<Self, BoxWorldError> {
        let grid = |component: fn(Vec2) -> f32| {
            GridOracle::sample([0.0, 0.0], [1.0, 1.0], [cells, cells], |s| component(f(s))).map_err(|e| {
                BoxWorldError::field("drift", "a finite drift on a grid of 3 to 4096 cells", e.to_string())
            })
        };
        let (x, y) = (grid(|v| v.x)?, grid(|v| v.y)?);
        let step = 1.0 / cells as f32;
        let max_norm = (0..=cells)
            .flat_map(|j| (0..=cells).map(move |i| Vec2::new(i as f32, j as f32) * step))
            .map(|s| f(s).length())
            .fold(0.0_f32, f32::max);
        Ok(Self { x, y, max_norm })
    }

    /// `d(s)`.
    #[inline]
    pub fn at(&self, s: Vec2) -> Vec2 {
        Vec2::new(self.x.value_grad_2d(s).0, self.y.value_grad_2d(s).0)
    }

    /// The largest `‖d‖` over the grid's points.
    pub fn max_norm(&self) -> f32 {
        self.max_norm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sampled_field_is_read_back_between_its_points() {
        let swirl = |s: Vec2| Vec2::new(-(s.y - 0.5), s.x - 0.5) * 0.04;
        let d = Drift::sample(32, swirl).unwrap();
        for s in [Vec2::new(0.3, 0.7), Vec2::new(0.51, 0.49), Vec2::new(0.9, 0.1)] {
            assert!((d.at(s) - swirl(s)).length() < 1e-5, "{s}: {} vs {}", d.at(s), swirl(s));
        }
        assert!((d.max_norm() - 0.04 * 0.5_f32.sqrt()).abs() < 1e-6);
        let err = Drift::sample(2, swirl).unwrap_err().to_string();
        assert!(err.contains("`drift`"), "{err}");
        assert!(Drift::sample(8, |_| Vec2::new(f32::NAN, 0.0)).is_err());
    }
}
