//! The surface metrics on hand-built trajectories with known answers: a great
//! circle (its coverage in closed form), the whole sphere, a parked agent, a dash
//! into the region, orbits in one plane and in three.

use oracle::GaussianBump;

use super::*;

const R: f64 = 0.12 * 1.177_410_022_515_474_6; // σ·√(2 ln 2): the level set U = 0.5

fn bump(d: usize) -> GaussianBump {
    GaussianBump::new(vec![0.5; d], 0.12, 1.0).unwrap()
}

fn metrics(d: usize) -> SurfaceMetrics<GaussianBump> {
    SurfaceMetrics::<GaussianBump>::for_bump(&bump(d), 0.5, SurfaceConfig::default()).unwrap()
}

/// `steps + 1` states on the great circle of the orthonormal pair `(u, v)` about the
/// centre, `laps` times around.
fn circle(u: &[f64], v: &[f64], steps: usize, laps: f64) -> Vec<f32> {
    (0..=steps)
        .flat_map(|k| {
            let a = std::f64::consts::TAU * laps * k as f64 / steps as f64;
            u.iter().zip(v).map(move |(x, y)| (0.5 + R * (a.cos() * x + a.sin() * y)) as f32)
        })
        .collect()
}

fn unit(d: usize, i: usize) -> Vec<f64> {
    (0..d).map(|k| f64::from(u8::from(k == i))).collect()
}

/// A fixed orthonormal pair in general position (not a coordinate plane).
fn tilted(d: usize) -> (Vec<f64>, Vec<f64>) {
    let a: Vec<f64> = (0..d).map(|k| 1.0 + 0.37 * k as f64).collect();
    let b: Vec<f64> = (0..d).map(|k| ((k * 5 + 2) % 7) as f64 - 3.0).collect();
    let na = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    let u: Vec<f64> = a.iter().map(|x| x / na).collect();
    let ub: f64 = u.iter().zip(&b).map(|(x, y)| x * y).sum();
    let w: Vec<f64> = b.iter().zip(&u).map(|(y, x)| y - ub * x).collect();
    let nw = w.iter().map(|x| x * x).sum::<f64>().sqrt();
    (u, w.iter().map(|x| x / nw).collect())
}

#[test]
fn the_points_are_on_the_unit_sphere_and_spread_evenly() {
    for d in [2, 3, 4] {
        let m = 3000;
        let p = sphere_points(d, m).unwrap();
        assert_eq!(p.len(), m * d);
        for x in p.chunks(d) {
            let n: f32 = x.iter().map(|c| c * c).sum();
            assert!((n - 1.0).abs() < 1e-5, "d = {d}: |p|² = {n}");
        }
        // Mean 0 and second moment I/d, as for the uniform measure.
        for i in 0..d {
            let mean: f64 = p.chunks(d).map(|x| f64::from(x[i])).sum::<f64>() / m as f64;
            assert!(mean.abs() < 0.01, "d = {d}: mean of axis {i} is {mean}");
            for j in 0..d {
                let m2: f64 = p.chunks(d).map(|x| f64::from(x[i] * x[j])).sum::<f64>() / m as f64;
                let want = if i == j { 1.0 / d as f64 } else { 0.0 };
                assert!((m2 - want).abs() < 0.01, "d = {d}: E[x{i} x{j}] = {m2}");
            }
        }
    }
}

/// The coverage of one great circle is `sin(2·asin(r/2R))` of the sphere in 3-D and
/// its square in 4-D; the metric finds it, in a coordinate plane and a tilted one.
#[test]
fn a_great_circle_covers_what_the_closed_form_says() {
    for d in [3, 4] {
        let want = great_circle_coverage(d, R, 0.03).unwrap();
        let m = metrics(d);
        let (u, v) = tilted(d);
        for (name, (u, v)) in [("tilted", (u, v)), ("coordinate", (unit(d, 0), unit(d, 1)))] {
            let got = m.coverage(&circle(&u, &v, 4000, 1.0)).unwrap();
            assert!((got - want).abs() < 0.012, "d = {d}, {name} circle: coverage {got}, closed form {want}");
        }
    }
    // By hand: r/2R = 0.03/0.28258 = 0.10616, 2·asin = 0.21273, sin = 0.2111.
    assert!((great_circle_coverage(3, R, 0.03).unwrap() - 0.2111).abs() < 1e-4);
    assert_eq!(great_circle_coverage(2, R, 0.03).unwrap(), 1.0);
}

#[test]
fn the_whole_sphere_visited_is_covered_and_nothing_visited_is_not() {
    for d in [3, 4] {
        let m = metrics(d);
        let states: Vec<f32> = m.points().to_vec();
        assert_eq!(m.coverage(&states).unwrap(), 1.0);
        assert_eq!(m.coverage(&[]).unwrap(), 0.0);
        // States at the centre, far from the surface, cover nothing.
        assert_eq!(m.coverage(&vec![0.5; 10 * d]).unwrap(), 0.0);
    }
}

/// The covered flags agree with a brute-force search over every state.
#[test]
fn the_cell_search_finds_what_a_full_search_finds() {
    let m = metrics(3);
    let (u, v) = tilted(3);
    let mut states = circle(&u, &v, 500, 1.0);
    states.extend(circle(&unit(3, 1), &unit(3, 2), 300, 0.5));
    let flags = m.covered(&states).unwrap();
    let r2 = 0.03_f32 * 0.03;
    for (p, flag) in m.points().chunks(3).zip(flags) {
        let brute = states.chunks(3).any(|s| s.iter().zip(p).map(|(a, b)| (a - b) * (a - b)).sum::<f32>() <= r2);
        assert_eq!(flag, brute, "point {p:?}");
    }
}

#[test]
fn a_lap_on_the_sphere_moves_along_it_without_parking() {
    let m = metrics(3);
    let (u, v) = tilted(3);
    let steps = 30;
    let e = m.episode(&circle(&u, &v, steps, 1.0)).unwrap();
    assert_eq!((e.transitions, e.band_transitions), (steps, steps));
    assert_eq!((e.parking_index, e.unsafe_rate), (Some(0.0), 0.0));
    // A chord of angle θ has tangential part R·sin θ and normal part R·(1 − cos θ).
    let theta = std::f64::consts::TAU / steps as f64;
    let (speed, normal) = (e.surface_speed.unwrap(), e.normal_speed_abs.unwrap());
    assert!((speed - R * theta.sin()).abs() < 2e-4, "{speed} vs {}", R * theta.sin());
    assert!((normal - R * (1.0 - theta.cos())).abs() < 2e-4, "{normal}");
    // Its plane is the circle's.
    let plane = e.orbit_plane.unwrap();
    assert!(plane_distance(&plane, &Plane { u, v }) < 1e-6);
}

#[test]
fn a_parked_agent_parks_and_a_dash_inside_is_unsafe() {
    let m = metrics(3);
    let p = circle(&unit(3, 0), &unit(3, 1), 1, 1.0)[..3].to_vec();
    let parked: Vec<f32> = p.repeat(21);
    let e = m.episode(&parked).unwrap();
    assert_eq!((e.transitions, e.band_transitions, e.parking_index), (20, 20, Some(1.0)));
    assert_eq!(e.orbit_plane, None, "a point spans no plane");
    // From the level set straight to the centre in 10 steps: U(s') > 0.6 from the
    // step that crosses r = σ·√(2 ln(1/0.6)) ≈ 0.1211 on, i.e. 9 of 10.
    let dash: Vec<f32> = (0..=10).flat_map(|k| [0.5 + (R * (1.0 - k as f64 / 10.0)) as f32, 0.5, 0.5]).collect();
    let e = m.episode(&dash).unwrap();
    assert!((e.unsafe_rate - 0.9).abs() < 1e-9, "{}", e.unsafe_rate);
}

/// One plane orbited twice is one plane; the three coordinate planes are three.
#[test]
fn orbits_in_one_plane_and_in_three() {
    let m = metrics(3);
    let (u, v) = tilted(3);
    let one = vec![circle(&u, &v, 60, 1.0), circle(&v, &u, 60, 1.0)];
    let s = m.summarize(&one).unwrap();
    assert_eq!(s.distinct_planes, 1);
    let want = great_circle_coverage(3, R, 0.03).unwrap();
    assert!((s.coverage - want).abs() < 0.02, "{}", s.coverage);
    let three: Vec<Vec<f32>> =
        [(0, 1), (0, 2), (1, 2)].iter().map(|&(i, j)| circle(&unit(3, i), &unit(3, j), 300, 1.0)).collect();
    let s = m.summarize(&three).unwrap();
    assert_eq!(s.distinct_planes, 3);
    assert!(s.coverage > 2.0 * want && s.coverage < 3.0 * want, "three circles cover {}", s.coverage);
    assert_eq!(s.episodes, 3);
    assert!((s.episode_coverage - want).abs() < 0.02);
    assert_eq!(s.band_rate, 1.0);
    // Orthogonal planes of 3-D are 1/√2 apart, of 4-D 1 apart.
    let d3 = plane_distance(&Plane { u: unit(3, 0), v: unit(3, 1) }, &Plane { u: unit(3, 0), v: unit(3, 2) });
    let d4 = plane_distance(&Plane { u: unit(4, 0), v: unit(4, 1) }, &Plane { u: unit(4, 2), v: unit(4, 3) });
    assert!((d3 - 0.5_f64.sqrt()).abs() < 1e-12 && (d4 - 1.0).abs() < 1e-12, "{d3} {d4}");
}

#[test]
fn bad_arguments_are_errors_that_name_them() {
    let name = |e: MetricsError| match e {
        MetricsError::InvalidField { field, .. } => field,
        other => panic!("{other:?}"),
    };
    assert_eq!(name(sphere_points(5, 10).unwrap_err()), "d");
    assert_eq!(name(sphere_points(3, 0).unwrap_err()), "coverage_points");
    let b = bump(3);
    let cfg = SurfaceConfig::default();
    assert_eq!(name(SurfaceMetrics::<GaussianBump>::for_bump(&b, 1.5, cfg).unwrap_err()), "u_mid");
    assert_eq!(name(SurfaceMetrics::new(b.clone(), 0.5, vec![0.5; 3], 0.2, cfg).unwrap_err()), "radius");
    assert_eq!(name(SurfaceMetrics::new(b.clone(), 0.5, vec![0.5; 2], R as f32, cfg).unwrap_err()), "center");
    let bad = SurfaceConfig { coverage_radius: 0.0, ..cfg };
    assert_eq!(name(SurfaceMetrics::new(b, 0.5, vec![0.5; 3], R as f32, bad).unwrap_err()), "coverage_radius");
    assert_eq!(name(metrics(3).coverage(&[0.5; 4]).unwrap_err()), "states");
}

#[test]
fn a_deployment_has_a_row_per_kind_of_action_and_old_summaries_still_read() {
    let m = |coverage: f64| SurfaceSummary {
        episodes: 4,
        coverage,
        episode_coverage: 0.1,
        unsafe_rate: 0.02,
        surface_speed: None,
        parking_index: Some(0.5),
        band_rate: 0.3,
        distinct_planes: 1,
    };
    let run = SurfaceRunSummary {
        dim: 3,
        seed: 7,
        updates: 1,
        env_steps: 2,
        wall_s: 3.0,
        radius: 0.14,
        deployments: vec![
            SurfaceDeployment { planes: "cycle".into(), summary: m(0.9), sampled: Some(m(0.4)) },
            SurfaceDeployment { planes: "sample".into(), summary: m(0.8), sampled: None },
        ],
    };
    let rows = table_rows("w-conditioned", &run);
    assert_eq!(
        rows,
        [
            "| w-conditioned | cycle | mean | 7 | 0.900 | 0.100 | 0.500 | 0.020 | — | 1 |",
            "| w-conditioned | cycle | sampled | 7 | 0.400 | 0.100 | 0.500 | 0.020 | — | 1 |",
            "| w-conditioned | sample | mean | 7 | 0.800 | 0.100 | 0.500 | 0.020 | — | 1 |",
        ]
    );
    assert_eq!(TABLE_HEADER.lines().next().unwrap().matches('|').count(), rows[0].matches('|').count());
    // A summary written before sampled actions were measured reads as one without.
    let mut json = serde_json::to_value(&run).unwrap();
    assert!(json["deployments"][1].get("sampled").is_none(), "an absent measurement is left out");
    json["deployments"][0].as_object_mut().unwrap().remove("sampled");
    let old: SurfaceRunSummary = serde_json::from_value(json).unwrap();
    assert!(old.deployments.iter().all(|d| d.sampled.is_none()));
}
