//! The deployment and its judgement with a scripted controller that reads its
//! rotation from the observation: one fixed plane collapses onto one circle, the
//! cycled planes cover the sphere.

use serde_json::json;
use shaping::SkewMatrix;

use super::*;
use crate::config::RunConfig;

/// The 3-D world without noise, so that a scripted orbit stays on its circle (with
/// the noise, the height of a fixed plane's orbit diffuses by about 0.01·√T).
fn config(rotation: &str) -> RunConfig {
    serde_json::from_value(json!({
        "oracle": { "kind": "gaussian", "center": [0.5, 0.5, 0.5], "sigma": 0.12 },
        "shaping": { "kind": "vector_field", "k_align": 1.25, "w": { "kind": "plane", "i": 0, "j": 1 } },
        "env": { "dim": 3, "start_lo": [0.05, 0.05, 0.05], "start_hi": [0.2, 0.2, 0.2], "rotation": rotation, "horizon": 150, "noise_std": 0.0 },
        "train": { "eval_every_updates": 0 }
    }))
    .unwrap()
}

/// Goes to the level set radially while turning `s − c` by 0.2 rad a step in the
/// rotation plane (exactly: `exp(θW) = I + sin θ·W + (1 − cos θ)·W²` for a unit
/// bivector `W`), so that on the sphere it runs along a circle parallel to the
/// plane; `W` is read from the observation (`W[0][1], W[0][2], W[1][2]` after the
/// state) or, for a fixed rotation, is the plane (0, 1).
fn controller(experiment: &Experiment) -> impl FnMut(&[f32]) -> Result<Vec<f32>, RunError> + '_ {
    let od = experiment.config().env.obs_dim();
    let radius = 0.12 * (2.0 * 2.0_f32.ln()).sqrt();
    move |obs: &[f32]| {
        let mut actions = Vec::new();
        for o in obs.chunks(od) {
            let s = &o[..3];
            let w = if od > 3 {
                let (a, b, c) = (o[3], o[4], o[5]);
                SkewMatrix::from_rows(&[vec![0.0, a, b], vec![-a, 0.0, c], vec![-b, -c, 0.0]]).unwrap()
            } else {
                SkewMatrix::plane(3, 0, 1, 1.0).unwrap()
            };
            let x: Vec<f32> = s.iter().map(|c| c - 0.5).collect();
            let (mut wx, mut wwx) = ([0.0; 3], [0.0; 3]);
            w.apply(&x, &mut wx);
            w.apply(&wx, &mut wwx);
            let theta = 0.2_f32;
            let turned: Vec<f32> = (0..3).map(|i| x[i] + theta.sin() * wx[i] + (1.0 - theta.cos()) * wwx[i]).collect();
            let r = x.iter().map(|c| c * c).sum::<f32>().sqrt().max(1e-6);
            let scale = (r + (radius - r).clamp(-0.08, 0.08)) / r;
            actions.extend((0..3).map(|i| turned[i] * scale - x[i]));
        }
        Ok(actions)
    }
}

#[test]
fn the_deployment_planes_are_orthonormal_and_distinct() {
    for (d, count) in [(3, 9), (4, 30)] {
        let p = deployment_planes(d);
        assert_eq!(p.len(), count * 2 * d);
        let planes: Vec<metrics::surface::Plane> = p
            .chunks(2 * d)
            .map(|pair| {
                shaping::check_plane(&pair[..d], &pair[d..]).unwrap();
                let f = |x: &[f32]| x.iter().map(|&c| f64::from(c)).collect();
                metrics::surface::Plane { u: f(&pair[..d]), v: f(&pair[d..]) }
            })
            .collect();
        assert_eq!(metrics::surface::distinct_planes(&planes, 0.3), count, "d = {d}");
    }
}

#[test]
fn one_plane_collapses_onto_a_circle_and_cycled_planes_cover_the_sphere() {
    let fixed = Experiment::new(&config("fixed")).unwrap();
    let conditioned = Experiment::new(&config("per_episode")).unwrap();
    assert!(fixed.metrics().is_err(), "a 3-D run has no plane metrics");
    let cfg = SurfaceConfig::default();
    let one = deploy(&fixed, 18, PlaneSchedule::Cycle, 3, &mut controller(&fixed)).unwrap();
    assert!(one.planes.is_empty());
    assert_eq!((one.episodes.len(), one.episodes[0].len()), (18, 151 * 3));
    let s = judge(&fixed, &one, cfg).unwrap();
    eprintln!("fixed: {s:?}");
    // Each episode circles one orbit parallel to the plane (0, 1), at the height it
    // reached the sphere: one circle's worth each, one plane in all.
    assert!(s.episode_coverage < 0.25, "an episode of one plane covers {}", s.episode_coverage);
    assert_eq!(s.distinct_planes, 1);
    let cycled = deploy(&conditioned, 18, PlaneSchedule::Cycle, 3, &mut controller(&conditioned)).unwrap();
    // Episode k has plane k mod 9.
    let set = deployment_planes(3);
    assert_eq!(cycled.planes[10], set[6..12].to_vec());
    let c = judge(&conditioned, &cycled, cfg).unwrap();
    eprintln!("cycled: {c:?}");
    assert!(c.episode_coverage < 0.25, "an episode covers {}", c.episode_coverage);
    assert!(c.coverage > 0.6, "cycled planes cover {}", c.coverage);
    assert!(c.distinct_planes >= 5, "{} planes", c.distinct_planes);
    // Episodes that reach the sphere near their plane's poles, where any rotation
    // of 3-D stands still (the flow's two fixed points), move slowly: some parking.
    assert!(c.unsafe_rate == 0.0 && s.parking_index == Some(0.0), "{c:?}");
    // Sampled planes are the batch's own draws, one per episode.
    let sampled = deploy(&conditioned, 18, PlaneSchedule::Sample, 3, &mut controller(&conditioned)).unwrap();
    assert!(sampled.planes.iter().all(|p| shaping::check_plane(&p[..3], &p[3..]).is_ok()));
    assert_ne!(sampled.planes, cycled.planes);
    let j = judge(&conditioned, &sampled, cfg).unwrap();
    eprintln!("sampled: {j:?}");
    assert!(j.coverage > 0.6 && j.distinct_planes >= 5, "sampled planes: {j:?}");
}

#[test]
fn a_world_beyond_the_plane_refuses_what_only_the_plane_has() {
    let mut c = config("fixed");
    c.train.eval_every_updates = 100;
    let e = Experiment::new(&c).unwrap_err().to_string();
    assert!(e.contains("train.eval_every_updates"), "{e}");
    let mut c = config("fixed");
    c.oracle = oracle::OracleConfig::pure_exploration();
    let e = Experiment::new(&c).unwrap_err().to_string();
    assert!(e.contains("oracle"), "{e}");
}

#[test]
fn a_finished_run_reads_back_as_it_was_deployed_and_judged() {
    let conditioned = Experiment::new(&config("per_episode")).unwrap();
    let cfg = SurfaceConfig::default();
    let metrics = surface_metrics(&conditioned, cfg).unwrap();
    let mut deployed = Vec::new();
    let mut judged = Vec::new();
    for schedule in PlaneSchedule::ALL {
        let deployment = deploy(&conditioned, 6, schedule, 5, &mut controller(&conditioned)).unwrap();
        let summary = judge(&conditioned, &deployment, cfg).unwrap();
        judged.push(SurfaceDeployment { planes: schedule.name().into(), summary, sampled: None });
        deployed.push((schedule.name().to_string(), deployment));
    }
    let summary = SurfaceRunSummary {
        dim: 3,
        seed: 5,
        updates: 0,
        env_steps: 0,
        wall_s: 0.0,
        radius: metrics.sphere().1,
        deployments: judged,
    };
    let dir = tempfile::tempdir().unwrap();
    assert!(read_finished(dir.path(), &metrics).unwrap().is_none(), "a folder without a summary is not finished");
    let (states, planes) = run::deployment_csv(3, &deployed);
    std::fs::write(dir.path().join("deployment.csv"), &states).unwrap();
    std::fs::write(dir.path().join("planes.csv"), &planes).unwrap();
    std::fs::write(dir.path().join("summary.json"), serde_json::to_string(&summary).unwrap()).unwrap();
    let (read, runs) = read_finished(dir.path(), &metrics).unwrap().unwrap();
    assert_eq!(read, summary);
    assert_eq!(runs.len(), 2);
    for (run, (name, deployment)) in runs.iter().zip(&deployed) {
        assert_eq!(&run.name, name);
        assert_eq!(&run.deployment, deployment, "{name}: the states and planes read back bit for bit");
        assert_eq!(run.covered, metrics.covered(&deployment.episodes.concat()).unwrap());
    }
    // A line with a field missing names the file and the line.
    let cut = &states[..states.trim_end().rfind(',').unwrap()];
    std::fs::write(dir.path().join("deployment.csv"), cut).unwrap();
    let e = read_finished(dir.path(), &metrics).err().expect("a cut file is refused").to_string();
    let last = cut.lines().count();
    assert!(e.contains("deployment.csv") && e.contains(&format!("line {last}")), "{e}");
}
