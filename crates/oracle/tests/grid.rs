//! The tabulated oracle: exact at its samples, close to the function it sampled
//! (value and gradient) between them, with a gradient that is the derivative of
//! what it returns, and bad grids refused by name.

use glam::Vec2;
use oracle::{GridOracle, Oracle, OracleConfig, OracleError};
use proptest::prelude::*;

fn bump_grid(cells: usize) -> (oracle::AnyOracle, GridOracle) {
    let u = OracleConfig::pure_exploration().build().unwrap();
    let grid = GridOracle::sample([0.0, 0.0], [1.0, 1.0], [cells, cells], |s| u.value_grad_2d(s).0).unwrap();
    (u, grid)
}

#[test]
fn it_passes_through_every_sample() {
    let (u, grid) = bump_grid(32);
    for (i, j) in [(0, 0), (16, 16), (20, 11), (32, 32), (5, 31)] {
        let s = Vec2::new(i as f32 / 32.0, j as f32 / 32.0);
        assert!((grid.value_grad_2d(s).0 - u.value_grad_2d(s).0).abs() < 1e-6, "at {s}");
    }
    assert_eq!(grid.scale(), 1.0);
}

proptest! {
    #[test]
    fn between_samples_it_follows_the_sampled_function(x in 0.02_f32..0.98, y in 0.02_f32..0.98) {
        let (u, grid) = bump_grid(64);
        let (want, want_g) = u.value_grad_2d(Vec2::new(x, y));
        let (got, got_g) = grid.value_grad_2d(Vec2::new(x, y));
        prop_assert!((got - want).abs() < 2e-3, "U {got} vs {want}");
        prop_assert!((got_g - want_g).length() < 0.05 * (1.0 + want_g.length()), "∇U {got_g} vs {want_g}");
        // Its gradient is the derivative of its own value.
        let h = 1e-3;
        let fx = (grid.value(&[x + h, y]) - grid.value(&[x - h, y])) / (2.0 * h);
        let fy = (grid.value(&[x, y + h]) - grid.value(&[x, y - h])) / (2.0 * h);
        prop_assert!((Vec2::new(fx, fy) - got_g).length() < 0.02 * (1.0 + got_g.length()), "{got_g} vs ({fx}, {fy})");
    }
}

#[test]
fn outside_the_box_the_edge_continues() {
    let (_, grid) = bump_grid(16);
    let (edge, _) = grid.value_grad_2d(Vec2::new(1.0, 0.5));
    let (out, g) = grid.value_grad_2d(Vec2::new(1.3, 0.5));
    assert_eq!(out, edge);
    assert_eq!(g.x, 0.0);
}

#[test]
fn bad_grids_are_refused_by_name() {
    let field = |r: Result<GridOracle, OracleError>| match r.unwrap_err() {
        OracleError::InvalidField { field, .. } => field,
        other => panic!("{other}"),
    };
    assert_eq!(field(GridOracle::sample([0.0, 0.0], [1.0, 1.0], [2, 8], |_| 0.0)), "cells.x");
    assert_eq!(field(GridOracle::sample([0.0, 0.0], [1.0, 1.0], [8, 5000], |_| 0.0)), "cells.y");
    assert_eq!(field(GridOracle::sample([0.0, 1.0], [1.0, 1.0], [8, 8], |_| 0.0)), "hi.y");
    assert_eq!(
        field(GridOracle::sample([0.0, 0.0], [1.0, 1.0], [8, 8], |s| if s.x > 0.5 { f32::NAN } else { 0.0 })),
        "values[5, 0]"
    );
}
