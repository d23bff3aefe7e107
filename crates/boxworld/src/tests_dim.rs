//! The box world beyond the plane: a `d`-dimensional step by hand, noise per axis,
//! rotation planes drawn per episode (uniform, orthonormal, observed, rewarded),
//! fixed planes for a deployment, determinism, checkpoints and bad input.

use oracle::{AnyOracle, Oracle, OracleConfig};
use shaping::{Shaping, ShapingConfig, SkewMatrix, VectorField};

use crate::*;

/// The surface world's oracle: one bump at the centre of `[0, 1]^d`.
fn bump(d: usize) -> AnyOracle {
    OracleConfig::Gaussian { center: vec![0.5; d], sigma: 0.12, amplitude: 1.0 }.build().unwrap()
}

fn world(d: usize) -> BoxWorldConfig {
    BoxWorldConfig { dim: d, start_lo: vec![0.05; d], start_hi: vec![0.2; d], ..Default::default() }
}

fn per_episode(d: usize) -> BoxWorldConfig {
    BoxWorldConfig { rotation: Rotation::PerEpisode, ..world(d) }
}

fn field(d: usize) -> VectorField {
    VectorField::new(0.5, SkewMatrix::plane(d, 0, 1, 1.0).unwrap()).unwrap().with_coefficients(1.25, 1.0).unwrap()
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[test]
fn a_3d_step_by_hand() {
    let config = BoxWorldConfig { noise_std: 0.0, ..world(3) };
    let v = field(3);
    let mut b = Batch::new(config, bump(3), Shaping::VectorField(v.clone()), 1, 7).unwrap();
    assert_eq!((b.dim(), b.obs_dim()), (3, 3));
    b.reset_to(&[0.3, 0.4, 0.5]).unwrap();
    // The second component is clipped to the action limit 0.1.
    b.step(&[0.05, 0.2, -0.05]).unwrap();
    let want = [0.35, 0.5, 0.45];
    for (got, want) in b.obs().iter().zip(want) {
        assert!((got - want).abs() < 1e-6, "s' = {:?}", b.obs());
    }
    let expected = Shaping::VectorField(v).reward(&bump(3), &[0.3, 0.4, 0.5], b.obs());
    assert_eq!(b.shaping_rewards()[0], expected);
    assert!(expected != 0.0);
    assert_eq!((b.rewards()[0], b.base_rewards()[0]), (expected, 0.0));
    // A wall clips the state, in the third axis as in the first two.
    b.reset_to(&[0.5, 0.5, 0.97]).unwrap();
    b.step(&[0.0, 0.0, 0.1]).unwrap();
    assert_eq!(b.obs()[2], 1.0);
}

#[test]
fn the_noise_has_standard_deviation_0_01_on_every_axis() {
    for d in [3, 4] {
        let n = 20_000;
        let mut b = Batch::new(world(d), bump(d), Shaping::None, n, 3).unwrap();
        b.reset_to(&vec![0.5; d * n]).unwrap();
        b.step(&vec![0.0; d * n]).unwrap();
        for axis in 0..d {
            let x: Vec<f32> = b.final_obs().chunks(d).map(|p| p[axis] - 0.5).collect();
            let mean = x.iter().sum::<f32>() / n as f32;
            let std = (x.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / n as f32).sqrt();
            assert!(mean.abs() < 3e-4 && (std - 0.01).abs() < 3e-4, "d = {d}, axis {axis}: mean {mean}, std {std}");
        }
        // The axes' noises are uncorrelated, pair by pair.
        let axis = |i: usize| -> Vec<f32> { b.final_obs().chunks(d).map(|p| p[i] - 0.5).collect() };
        for i in 0..d {
            for j in i + 1..d {
                let (x, y) = (axis(i), axis(j));
                let corr = dot(&x, &y) / (dot(&x, &x) * dot(&y, &y)).sqrt();
                assert!(corr.abs() < 0.03, "d = {d}: correlation {corr} between axes {i} and {j}");
            }
        }
    }
}

#[test]
fn starts_are_uniform_in_the_start_box_on_every_axis() {
    let n = 4000;
    let config = BoxWorldConfig { start_lo: vec![0.1, 0.2, 0.3], start_hi: vec![0.2, 0.2, 0.9], ..world(3) };
    let b = Batch::new(config, bump(3), Shaping::None, n, 11).unwrap();
    let axis = |i: usize| b.positions().chunks(3).map(move |p| p[i]);
    assert!(axis(0).all(|x| (0.1..0.2).contains(&x)));
    assert!(axis(1).all(|x| x == 0.2), "an empty interval starts at its end");
    let mean = axis(2).sum::<f32>() / n as f32;
    assert!((mean - 0.6).abs() < 0.01, "mean of the third axis {mean}");
}

#[test]
fn a_plane_per_episode_is_orthonormal_uniform_observed_and_rewarded() {
    let d = 3;
    let n = 6000;
    let v = field(d);
    let mut b = Batch::new(per_episode(d), bump(d), Shaping::VectorField(v.clone()), n, 5).unwrap();
    assert_eq!(b.obs_dim(), 3 + 3);
    // Every plane is an orthonormal pair, and the observation carries its W[i][j], i < j.
    let check = |b: &Batch| {
        for (k, (p, o)) in b.planes().chunks(2 * d).zip(b.obs().chunks(b.obs_dim())).enumerate() {
            let (u, w) = p.split_at(d);
            assert!((dot(u, u) - 1.0).abs() < 1e-5 && (dot(w, w) - 1.0).abs() < 1e-5 && dot(u, w).abs() < 1e-5);
            let m = SkewMatrix::from_plane(u, w).unwrap();
            assert_eq!(&o[..d], &b.positions()[d * k..d * (k + 1)]);
            assert_eq!(&o[d..], &[m.get(0, 1), m.get(0, 2), m.get(1, 2)], "environment {k}");
        }
    };
    check(&b);
    // Uniform planes: the normal u × v is uniform on the sphere, so E[n nᵀ] = I/3.
    let mut second = [0.0_f64; 3];
    for p in b.planes().chunks(2 * d) {
        let (u, w) = p.split_at(d);
        let normal = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
        for (s, x) in second.iter_mut().zip(normal) {
            *s += f64::from(x * x) / n as f64;
        }
    }
    assert!(second.iter().all(|s| (s - 1.0 / 3.0).abs() < 0.02), "E[n_i²] = {second:?}");
    // The reward uses each environment's own plane.
    let (s, planes) = (b.positions().to_vec(), b.planes().to_vec());
    let actions: Vec<f32> = (0..d * n).map(|k| 0.1 * ((k % 7) as f32 / 3.0 - 1.0)).collect();
    b.step(&actions).unwrap();
    let oracle = bump(d);
    for k in (0..n).step_by(97) {
        let (s, sn) = (&s[d * k..d * (k + 1)], &b.positions()[d * k..d * (k + 1)]);
        let mut g = vec![0.0; d];
        let u = oracle.value_grad(s, &mut g);
        let delta: Vec<f32> = sn.iter().zip(s).map(|(a, b)| a - b).collect();
        let want = v.terms_in_plane(u, &g, 0.0, &delta, planes[2 * d * k..2 * d * (k + 1)].split_at(d)).total();
        assert_eq!(b.shaping_rewards()[k], want, "environment {k}");
    }
    // A new episode draws a new plane; the running one keeps its own.
    for _ in 1..60 {
        b.step(&actions).unwrap();
        if b.truncated().iter().any(|&t| t) {
            break;
        }
        assert_eq!(b.planes(), &planes[..], "a plane changed inside an episode");
    }
    assert!(b.truncated().iter().all(|&t| t));
    assert!(b.planes().chunks(2 * d).zip(planes.chunks(2 * d)).all(|(a, p)| a != p));
    check(&b);
}

#[test]
fn a_deployment_fixes_each_environment_s_plane() {
    let d = 3;
    let mut b = Batch::new(per_episode(d), bump(d), Shaping::VectorField(field(d)), 5, 1).unwrap();
    // The coordinate planes (0, 1), (0, 2), (1, 2).
    let planes = vec![
        1.0, 0.0, 0.0, 0.0, 1.0, 0.0, //
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, //
        0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
    ];
    b.set_planes(Some(planes.clone())).unwrap();
    b.reset();
    for k in 0..5 {
        let j = k % 3;
        assert_eq!(&b.planes()[6 * k..6 * (k + 1)], &planes[6 * j..6 * (j + 1)], "environment {k}");
    }
    assert_eq!(&b.obs()[3..6], &[1.0, 0.0, 0.0], "W[0][1] = 1 in the plane (0, 1)");
    // Bad planes are refused by name, and nothing changes.
    let name = |r: Result<(), BoxWorldError>| match r {
        Err(BoxWorldError::InvalidField { field, .. }) => field,
        other => panic!("expected a field error, got {other:?}"),
    };
    let mut skewed = planes.clone();
    skewed[10] = 0.5;
    assert_eq!(name(b.set_planes(Some(skewed))), "planes[1]");
    assert_eq!(name(b.set_planes(Some(planes[..5].to_vec()))), "planes");
    assert_eq!(name(b.set_planes(Some(Vec::new()))), "planes");
    b.set_planes(None).unwrap();
    b.reset();
    assert!(b.planes()[..6] != planes[..6], "back to drawing");
    let mut fixed = Batch::new(world(d), bump(d), Shaping::VectorField(field(d)), 1, 1).unwrap();
    assert_eq!(name(fixed.set_planes(Some(planes))), "rotation");
}

/// Every observation, reward and flag of 130 steps of three chunks and a bit.
fn trajectory(config: &BoxWorldConfig, threads: usize) -> Vec<u32> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let d = config.dim;
    pool.install(|| {
        let n = 3 * ENV_CHUNK + 17;
        let mut b = Batch::new(config.clone(), bump(d), Shaping::VectorField(field(d)), n, 99).unwrap();
        let mut record = Vec::new();
        for step in 0..130 {
            let actions: Vec<f32> =
                (0..d * n).map(|k| 0.12 * (((k * 31 + step * 17) % 23) as f32 / 11.0 - 1.0)).collect();
            b.step(&actions).unwrap();
            record.extend(b.obs().iter().chain(b.final_obs()).chain(b.rewards()).map(|x| x.to_bits()));
            record.extend(b.truncated().iter().map(|&f| u32::from(f)));
        }
        record
    })
}

#[test]
fn identical_on_one_and_two_threads_in_any_dimension() {
    for config in [
        world(3),
        BoxWorldConfig { dynamics: Dynamics::Real, time_embedding: TimeEmbedding::Fourier(2), ..per_episode(4) },
        per_episode(2),
    ] {
        assert!(trajectory(&config, 1) == trajectory(&config, 2), "d = {}: trajectories differ", config.dim);
    }
}

#[test]
fn a_restored_3d_batch_continues_exactly() {
    let config = BoxWorldConfig { dynamics: Dynamics::Real, ..per_episode(3) };
    let make = || Batch::new(config.clone(), bump(3), Shaping::VectorField(field(3)), 5, 9).unwrap();
    let mut a = make();
    let actions = |k: usize| -> Vec<f32> { (0..15).map(|i| ((i * 7 + k * 3) % 11) as f32 / 50.0 - 0.1).collect() };
    for k in 0..37 {
        a.step(&actions(k)).unwrap();
    }
    let json = serde_json::to_string(&a.state()).unwrap();
    let mut b = make();
    b.restore(serde_json::from_str(&json).unwrap()).unwrap();
    assert_eq!((a.obs(), a.planes()), (b.obs(), b.planes()));
    for k in 37..150 {
        a.step(&actions(k)).unwrap();
        b.step(&actions(k)).unwrap();
        assert_eq!((a.obs(), a.rewards(), a.truncated()), (b.obs(), b.rewards(), b.truncated()));
        assert_eq!(a.episodes(), b.episodes());
    }
    // A state whose plane is not orthonormal is refused by name, and nothing changes.
    let before = b.state();
    let mut bad = b.state();
    bad.plane[7] += 0.5;
    let err = b.restore(bad).unwrap_err().to_string();
    assert!(err.contains("state.plane[1]"), "{err}");
    assert!(b.state() == before);
    // So is a 2-D state.
    let planar = Batch::new(BoxWorldConfig::default(), bump(2), Shaping::None, 5, 9).unwrap().state();
    assert!(b.restore(planar).unwrap_err().to_string().contains("state.pos"));
}

#[test]
fn a_2d_checkpoint_has_no_fields_of_other_worlds() {
    let b = Batch::new(BoxWorldConfig::default(), bump(2), Shaping::None, 3, 1).unwrap();
    let json = serde_json::to_value(b.state()).unwrap();
    assert!(json.get("grad").is_none() && json.get("plane").is_none(), "{json}");
    let config = serde_json::to_value(BoxWorldConfig::default()).unwrap();
    assert!(config.get("dim").is_none() && config.get("rotation").is_none(), "{config}");
    let back: BoxWorldConfig = serde_json::from_value(config).unwrap();
    assert_eq!(back, BoxWorldConfig::default());
    let three: BoxWorldConfig = serde_json::from_str(
        r#"{"dim": 3, "start_lo": [0, 0, 0], "start_hi": [0.1, 0.1, 0.1], "rotation": "per_episode"}"#,
    )
    .unwrap();
    assert_eq!(three, BoxWorldConfig { start_hi: vec![0.1; 3], start_lo: vec![0.0; 3], ..per_episode(3) });
    assert_eq!(three.obs_dim(), 6);
}

#[test]
fn bad_dimensions_are_errors_that_name_the_field() {
    let name =
        |config: BoxWorldConfig, oracle: AnyOracle, shaping: Shaping| match Batch::new(config, oracle, shaping, 1, 0) {
            Err(BoxWorldError::InvalidField { field, .. }) => field,
            other => panic!("expected a field error, got {other:?}"),
        };
    assert_eq!(name(BoxWorldConfig { dim: 1, ..world(1) }, bump(1), Shaping::None), "dim");
    assert_eq!(name(BoxWorldConfig { dim: MAX_DIM + 1, ..world(9) }, bump(9), Shaping::None), "dim");
    assert_eq!(name(BoxWorldConfig { dim: 3, ..Default::default() }, bump(3), Shaping::None), "start_lo");
    assert_eq!(name(BoxWorldConfig { start_hi: vec![0.2; 2], ..world(3) }, bump(3), Shaping::None), "start_hi");
    let goal = BoxWorldConfig { task: TaskConfig::goal_directed(), ..world(3) };
    assert_eq!(name(goal, bump(3), Shaping::None), "task");
    let intrinsic = ShapingConfig::state_intrinsic().build(3).unwrap();
    assert_eq!(name(per_episode(3), bump(3), intrinsic), "rotation");
    assert!(matches!(
        Batch::new(world(3), bump(2), Shaping::None, 1, 0),
        Err(BoxWorldError::OracleDimension { oracle: 2, world: 3 })
    ));
    assert!(matches!(
        Batch::new(world(3), bump(3), Shaping::VectorField(field(2)), 1, 0),
        Err(BoxWorldError::Shaping(shaping::ShapingError::Dimension { w: 2, oracle: 3 }))
    ));
    let mut b = Batch::new(world(3), bump(3), Shaping::None, 2, 0).unwrap();
    let err = b.step(&[0.0, 0.0, 0.0, 0.0, f32::NAN, 0.0]).unwrap_err();
    assert!(matches!(err, BoxWorldError::InvalidAction { env: 1, component: 1, .. }), "{err}");
    assert!(matches!(b.step(&[0.0; 4]), Err(BoxWorldError::BufferLength { argument: "actions", expected: 6, got: 4 })));
    let drift = Drift::sample(4, |_| glam::Vec2::ZERO).unwrap();
    assert!(b.set_drift(Some(drift)).unwrap_err().to_string().contains("drift"));
    assert!(b.drift().is_none());
}
