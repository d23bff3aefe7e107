//! The ensemble oracle: low where its data are and high away from them, a
//! gradient that is the derivative of its value, the correction it learned, and
//! its tabulated form read by the box world.

use boxworld::{Batch, BoxWorldConfig, Dynamics, Rect, RegionWalk};
use experiments::ensemble::{Ensemble, EnsembleConfig};
use oracle::{Oracle, OracleConfig};
use shaping::ShapingConfig;

/// A dataset from the real dynamics, collected in the start region and a
/// corridor along the bottom edge.
fn data() -> boxworld::Transitions {
    let config = BoxWorldConfig { dynamics: Dynamics::Real, ..Default::default() };
    let u = OracleConfig::pure_exploration().build().unwrap();
    let mut batch = Batch::new(config, u, ShapingConfig::None.build(2).unwrap(), 32, 1).unwrap();
    let region = vec![Rect { lo: [0.02, 0.02], hi: [0.25, 0.25] }, Rect { lo: [0.2, 0.02], hi: [0.9, 0.12] }];
    RegionWalk::new(region, 0.1, 2).unwrap().collect(&mut batch, 100).unwrap()
}

#[test]
fn the_ensemble_knows_its_data_and_not_the_rest() {
    tch::set_num_threads(1);
    let e = Ensemble::fit(EnsembleConfig { updates: 800, ..EnsembleConfig::default() }, &data()).unwrap();
    let (u, g) = e.value_grad(&[0.1, 0.1, 0.6, 0.06, 0.8, 0.8, 0.2, 0.9]);
    assert!(u[0] < 0.5 * u[2] && u[1] < 0.5 * u[2], "inside the data {:?}, far from it {}", &u[..2], u[2]);
    assert!(u[3] > 2.0 * u[0], "the opposite corner {} against the data {}", u[3], u[0]);
    // The gradient is the derivative of the value.
    let h = 1e-3_f32;
    for (k, s) in [[0.4_f32, 0.3], [0.8, 0.8]].iter().enumerate() {
        let (p, _) = e.value_grad(&[s[0] + h, s[1], s[0] - h, s[1], s[0], s[1] + h, s[0], s[1] - h]);
        let fd = [(p[0] - p[1]) / (2.0 * h), (p[2] - p[3]) / (2.0 * h)];
        let (_, g) = e.value_grad(s);
        for i in 0..2 {
            assert!((g[i] - fd[i]).abs() < 1e-2 * (1.0 + g[i].abs()), "point {k}, ∂{i}: {} vs {}", g[i], fd[i]);
        }
    }
    assert_eq!(g.len(), 8);
    // The real dynamics add zero-mean noise: the learned correction is small.
    let c = e.correction(&[0.1, 0.1, 0.5, 0.06]);
    assert!(c.iter().all(|x| x.abs() < 0.01), "correction {c:?}");
    // Tabulated for the box world, it reads the same values at the grid's points.
    let grid = e.to_grid(32).unwrap();
    let (at, _) = e.value_grad(&[0.25, 0.5]);
    assert!((grid.value(&[0.25, 0.5]) - at[0]).abs() < 1e-5);
    assert!(
        Ensemble::fit(EnsembleConfig { members: 1, ..EnsembleConfig::default() }, &data())
            .unwrap_err()
            .to_string()
            .contains("members")
    );
}
