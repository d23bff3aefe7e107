//! Recordings as a person sees them: each test writes a recording, has the Rerun
//! viewer (`rerun-sdk==0.36.3`) render it headless, and checks the screenshot's
//! pixels.
//!
//! These tests need the viewer and a Vulkan renderer (on a machine without a GPU,
//! Debian's software one: `apt-get install -y mesa-vulkan-drivers`), so they are
//! ignored by a plain `cargo test`. `cargo xtask test` runs them with
//! `FRONTIER_RERUN` set to its viewer, or says that it skipped them and why.

use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use experiments::config::RunConfig;
use experiments::output::record::{LEVEL_SET_COLOR, Recorder, SIMULATOR_COLOR, Viewer};
use experiments::output::scene::{Scene, drawn_points};
use experiments::run::{RunOptions, run_to_dir};
use experiments::train::{Experiment, TrainConfig};
use glam::Vec2;

/// The red of the viewer's error marker (a view that cannot show its data).
const ERROR_MARKER: [u8; 3] = [236, 0, 79];
/// The lowest colour of the heat map's scale (viridis at 0): the box's far corners.
const HEAT_FLOOR: [u8; 3] = [68, 1, 84];

/// A screenshot: `width × height` RGB pixels, row-major from the top.
struct Shot {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Shot {
    fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let k = 3 * (y * self.width + x);
        [self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]]
    }

    /// Pixels within `tol` (Euclidean, in RGB) of `c`, in the columns `x0..x1`.
    fn matching(&self, c: [u8; 3], tol: f32, x0: usize, x1: usize) -> Vec<(usize, usize)> {
        let mut v = Vec::new();
        for y in 0..self.height {
            for x in x0..x1.min(self.width) {
                if close(self.pixel(x, y), c, tol) {
                    v.push((x, y));
                }
            }
        }
        v
    }

    /// Whether some pixel within `r` of `(x, y)` is within `tol` of `c`.
    fn near(&self, (x, y): (usize, usize), r: usize, c: [u8; 3], tol: f32) -> bool {
        let ys = y.saturating_sub(r)..(y + r + 1).min(self.height);
        ys.into_iter()
            .any(|y| (x.saturating_sub(r)..(x + r + 1).min(self.width)).any(|x| close(self.pixel(x, y), c, tol)))
    }
}

fn close(a: [u8; 3], b: [u8; 3], tol: f32) -> bool {
    let d: f32 = a.iter().zip(b).map(|(&a, b)| (f32::from(a) - f32::from(b)).powi(2)).sum();
    d.sqrt() <= tol
}

/// The viewer binary that `cargo xtask test` passes in.
fn viewer() -> PathBuf {
    std::env::var_os("FRONTIER_RERUN").map(PathBuf::from).expect(
        "FRONTIER_RERUN must name the `rerun` binary of rerun-sdk==0.36.3: run these tests with `cargo xtask test`",
    )
}

/// A viewer started in a process group of its own. `rerun` (rerun-sdk's `bin/rerun`)
/// is a Python entry script that runs the viewer binary as its child: killing the
/// script alone leaves the viewer running, listening, orphaned. Killing the group
/// ends both; it happens on drop too, so a failing test leaves no viewer behind.
struct ViewerGroup(std::process::Child);

impl ViewerGroup {
    fn spawn(cmd: &mut Command) -> Self {
        use std::os::unix::process::CommandExt as _;
        Self(
            cmd.process_group(0)
                .spawn()
                .unwrap_or_else(|e| panic!("cannot start the viewer {}: {e}", viewer().display())),
        )
    }

    /// SIGKILL to every process of the group, then the script reaped.
    fn kill(&mut self) {
        let group = i32::try_from(self.0.id()).expect("a pid fits an i32");
        // SAFETY: `kill` only sends a signal; a group already gone is ESRCH.
        unsafe { libc::kill(-group, libc::SIGKILL) };
        self.0.wait().ok();
    }
}

impl Drop for ViewerGroup {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Renders `rrd` headless at 1600×1000 points, as `cargo xtask viewer` would show it.
fn screenshot(rrd: &Path) -> Shot {
    let png = rrd.with_extension("png");
    let mut child = ViewerGroup::spawn(
        Command::new(viewer())
            // A port of its own: a viewer already listening (the user's, or another
            // test's) must not take the recording.
            .args(["--headless", "--port", "auto", "--bind", "127.0.0.1", "--renderer", "vulkan"])
            .args(["--window-size", "1600x1000", "--screenshot-to"])
            .arg(&png)
            .arg(rrd)
            // Without the notifications that would cover the top right of the window.
            .env("RUST_LOG", "error")
            .stdout(Stdio::null())
            .stderr(Stdio::piped()),
    );
    let deadline = Instant::now() + Duration::from_secs(180);
    let status = loop {
        if let Some(status) = child.0.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            child.kill();
            panic!("the viewer took more than 180 s to render {}", rrd.display());
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.0.stderr.take().unwrap(), &mut stderr).unwrap();
    assert!(
        status.success() && png.is_file(),
        "the viewer could not render {} ({status}); with no GPU it needs Debian's software Vulkan \
         (`apt-get install -y mesa-vulkan-drivers`):\n{stderr}",
        rrd.display()
    );
    let bytes = std::fs::read(&png).unwrap();
    let mut reader = png::Decoder::new(Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        other => panic!("unexpected screenshot colour type {other:?}"),
    };
    let rgb = buf[..info.buffer_size()].chunks(channels).flat_map(|p| [p[0], p[1], p[2]]).collect();
    Shot { width: info.width as usize, height: info.height as usize, rgb }
}

/// Where the world view draws the unit square: the bounding box of the heat map's
/// floor colour in the left half of the window, `(left, top, width, height)`.
fn world_square(shot: &Shot) -> (f32, f32, f32, f32) {
    let floor = shot.matching(HEAT_FLOOR, 30.0, 0, shot.width / 2);
    assert!(floor.len() > 10_000, "no heat map in the world view ({} pixels of its colour)", floor.len());
    let (x0, x1) = (floor.iter().map(|p| p.0).min().unwrap(), floor.iter().map(|p| p.0).max().unwrap());
    let (y0, y1) = (floor.iter().map(|p| p.1).min().unwrap(), floor.iter().map(|p| p.1).max().unwrap());
    let (w, h) = ((x1 - x0 + 1) as f32, (y1 - y0 + 1) as f32);
    assert!((w / h - 1.0).abs() < 0.05, "the box is drawn {w}×{h} pixels: not square");
    (x0 as f32, y0 as f32, w, h)
}

/// The pixel at which the world view shows the state `s`, `y` up.
fn to_pixel((left, top, w, h): (f32, f32, f32, f32), s: Vec2) -> (usize, usize) {
    ((left + s.x * w) as usize, (top + (1.0 - s.y) * h) as usize)
}

/// Asserts that no view shows the viewer's error marker.
fn assert_no_error_marker(shot: &Shot, what: &str) {
    let red = shot.matching(ERROR_MARKER, 40.0, 0, shot.width);
    assert!(red.len() < 30, "{what}: {} pixels of the error marker's red, near {:?}", red.len(), red.first());
}

fn shipped(scenario: &str, design: &str) -> RunConfig {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/default").join(scenario);
    RunConfig::from_profile(&dir, design).unwrap().resolved().unwrap()
}

/// The shipped config of `scenario` and `design` with small networks and a short
/// schedule: `env_steps` on 4 environments, updates from `warmup_steps` on, one
/// per batch step, an evaluation of 4 episodes every `eval_every_updates`.
fn small(scenario: &str, design: &str, env_steps: usize, warmup_steps: usize, eval_every_updates: usize) -> RunConfig {
    let mut run = shipped(scenario, design);
    run.learner.actor = serde_json::from_str(r#"{"kind": "gaussian", "hidden": 32}"#).unwrap();
    (run.learner.critic_hidden, run.learner.batch_size) = (32, 32);
    run.train = TrainConfig {
        n_envs: 4,
        env_steps,
        warmup_steps,
        updates_per_step: 1,
        eval_every_updates,
        eval_episodes: 4,
        seed: 0,
        lr_schedule: Default::default(),
        checkpoint_every_updates: 0,
    };
    run.record.log_every_updates = 10;
    run
}

/// Runs `run` on the CPU into `dir`, streaming to `viewer`, without a progress bar.
fn run_into(run: &RunConfig, dir: &Path, viewer: Viewer, name: &str) -> experiments::run::Outcome {
    let stop = AtomicBool::new(false);
    let opts = RunOptions {
        device: tch::Device::Cpu,
        agent_threads: 1,
        viewer,
        name: name.into(),
        stop: &stop,
        report: &|_: &str| {},
        resume: false,
    };
    run_to_dir(run, dir, &opts).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Writes a recording of `scene` with `episodes` as the final simulator evaluation.
fn record(dir: &Path, name: &str, scene: &Scene, episodes: &[Vec<Vec2>]) -> PathBuf {
    let path = dir.join(format!("{name}.rrd"));
    let recorder = Recorder::create(name, &path, &Viewer::None, scene).unwrap();
    recorder.evaluation(1000, "simulator", episodes).unwrap();
    recorder.finish().unwrap();
    path
}

/// States spread along the level set, every component, to be looked up on screen.
fn level_set_samples(scene: &Scene) -> Vec<Vec2> {
    let points: Vec<Vec2> = scene.level_set.iter().flat_map(drawn_points).collect();
    let every = (points.len() / 150).max(1);
    points.into_iter().step_by(every).collect()
}

#[test]
#[ignore = "needs the Rerun viewer and a Vulkan renderer: run by `cargo xtask test`"]
fn the_world_view_shows_the_orbit_on_the_level_set_and_not_a_parked_agent() {
    let tmp = tempfile::tempdir().unwrap();
    // The goal-directed scene: its level set is not symmetric top to bottom, so a
    // view drawn `y` down would put it elsewhere.
    let run = shipped("goal-directed", "vector-field");
    let scene =
        Scene::new(&Experiment::new(&run).unwrap(), run.record.heat_resolution, run.record.arrows_per_axis).unwrap();
    let start = Vec2::new(0.1, 0.1);
    // Orbiting: every level-set component traced once from the start, weaving
    // across it by ±0.003 as an agent in the band does.
    let weave = |(k, s): (usize, Vec2)| {
        let (_, g) = oracle::Oracle::value_grad_2d(&scene.oracle, s);
        s + g.normalize_or_zero() * 0.003 * if k % 2 == 0 { 1.0 } else { -1.0 }
    };
    let orbit: Vec<Vec<Vec2>> = scene
        .level_set
        .iter()
        .map(|c| std::iter::once(start).chain(drawn_points(c).into_iter().enumerate().map(weave)).collect())
        .collect();
    // Parked: straight to one point of the level set, then stay.
    let spot = scene.level_set[0].points[0];
    let parked: Vec<Vec<Vec2>> =
        (0..8).map(|_| (0..=40).map(|k| start.lerp(spot, (k as f32 / 20.0).min(1.0))).collect()).collect();
    let samples = level_set_samples(&scene);
    let share = |shot: &Shot, c: [u8; 3], tol: f32| {
        let square = world_square(shot);
        // The level set is drawn over the trajectories, 2 × 0.0012 of the box wide
        // (≈ 3 pixels here): look just beyond it.
        let hits = samples.iter().filter(|&&s| shot.near(to_pixel(square, s), 8, c, tol)).count();
        hits as f32 / samples.len() as f32
    };

    let shot = screenshot(&record(tmp.path(), "orbit", &scene, &orbit));
    assert_no_error_marker(&shot, "orbit");
    let on_orbit = share(&shot, SIMULATOR_COLOR, 60.0);
    assert!(on_orbit > 0.9, "the orbit's colour on only {on_orbit:.2} of the level set");

    let shot = screenshot(&record(tmp.path(), "parked", &scene, &parked));
    assert_no_error_marker(&shot, "parked");
    let on_parked = share(&shot, SIMULATOR_COLOR, 60.0);
    assert!(on_parked < 0.1, "a parked agent's colour on {on_parked:.2} of the level set");
    // Where no trajectory covers it, the level set itself is on screen, `y` up.
    let white = share(&shot, LEVEL_SET_COLOR, 40.0);
    assert!(white > 0.85, "the level set drawn at only {white:.2} of its places (`y` up)");
}

#[test]
#[ignore = "needs the Rerun viewer and a Vulkan renderer: run by `cargo xtask test`"]
fn a_short_run_opens_on_views_that_all_have_data() {
    let tmp = tempfile::tempdir().unwrap();
    for (scenario, design) in [("goal-directed", "vector-field"), ("pure-exploration", "state-intrinsic")] {
        let run = small(scenario, design, 480, 240, 20);
        let dir = tmp.path().join(scenario);
        run_into(&run, &dir, Viewer::None, &format!("{scenario}/{design}"));
        let shot = screenshot(&dir.join("recording.rrd"));
        assert_no_error_marker(&shot, scenario);
        let square = world_square(&shot);
        let (left, top, w, h) = square;
        let inside = shot.matching(SIMULATOR_COLOR, 60.0, left as usize, (left + w) as usize);
        let inside = inside.iter().filter(|p| (p.1 as f32) >= top && (p.1 as f32) < top + h).count();
        assert!(inside > 100, "{scenario}: the final evaluation's episodes are not in the world view");
    }
}

#[test]
#[ignore = "needs the Rerun viewer: run by `cargo xtask test`"]
fn a_viewer_that_goes_away_mid_run_costs_neither_the_run_nor_the_file() {
    // A free port for the viewer's gRPC server (`rerun --serve-grpc`: the
    // viewer's receiving end, without a window).
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut server = ViewerGroup::spawn(
        Command::new(viewer())
            .args(["--serve-grpc", "--bind", "127.0.0.1", "--port", &port.to_string()])
            .env("RUST_LOG", "error")
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let deadline = Instant::now() + Duration::from_secs(30);
    while experiments::output::record::check_viewer(&url).is_err() {
        assert!(Instant::now() < deadline, "the gRPC server did not start");
        std::thread::sleep(Duration::from_millis(200));
    }
    let run = small("pure-exploration", "vector-field", 8000, 200, 200);
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("seed-0");
    // The viewer goes away while the run trains: once its first evaluation is
    // written (after 200 of its 1 950 updates), not after a fixed time, which a
    // fast machine outruns.
    let first_eval = dir.join("train_metrics.csv");
    let killer = std::thread::spawn(move || {
        let deadline = Instant::now() + Duration::from_secs(300);
        while !first_eval.exists() {
            assert!(Instant::now() < deadline, "the run never wrote its first evaluation");
            std::thread::sleep(Duration::from_millis(20));
        }
        server.kill();
        // Gone means its port is closed, not just its entry script reaped.
        let deadline = Instant::now() + Duration::from_secs(30);
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            assert!(Instant::now() < deadline, "the viewer still listens on {port} after its group was killed");
            std::thread::sleep(Duration::from_millis(50));
        }
        Instant::now()
    });
    // It panics, naming the error, if the run does not go on without its viewer.
    let outcome = run_into(&run, &dir, Viewer::Connect(url), "pure-exploration/vector-field/seed-0");
    let (ended, killed) = (Instant::now(), killer.join().unwrap());
    assert!(killed < ended, "the run ended before its viewer went away: make it longer");
    assert!(!outcome.stopped);
    assert_eq!(outcome.curve.len(), (8000 - 200) / 4 / 200, "every evaluation took place");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["updates"], (8000 - 200) / 4);
    // The file has everything: the viewer renders its end, error-free.
    let shot = screenshot(&dir.join("recording.rrd"));
    assert_no_error_marker(&shot, "after the viewer went away");
    world_square(&shot);
}

/// The surface scenario's recording opens on its 3-D views, one per deployment:
/// the level sphere's covered points in yellow and the others in grey, the
/// trajectories in their planes' colours. A deployment along one great circle shows
/// less yellow than one along three.
#[test]
#[ignore = "needs the Rerun viewer and a Vulkan renderer: run by `cargo xtask test`"]
fn the_surface_recording_opens_on_3d_views_of_the_sphere_and_its_coverage() {
    use experiments::metrics::surface::{SurfaceConfig, SurfaceMetrics};
    use experiments::surface::Deployment;
    use experiments::surface::record::{RecordPanel, write};
    let tmp = tempfile::tempdir().unwrap();
    let bump = oracle::GaussianBump::new(vec![0.5; 3], 0.12, 1.0).unwrap();
    let metrics = SurfaceMetrics::<oracle::GaussianBump>::for_bump(&bump, 0.5, SurfaceConfig::default()).unwrap();
    let radius = metrics.sphere().1;
    let circle = |i: usize, j: usize| -> Vec<f32> {
        (0..=240)
            .flat_map(|k| {
                let a = k as f32 / 240.0 * std::f32::consts::TAU;
                let mut p = [0.5_f32; 3];
                p[i] += radius * a.cos();
                p[j] += radius * a.sin();
                p
            })
            .collect()
    };
    let plane =
        |i: usize, j: usize| -> Vec<f32> { (0..6).map(|k| f32::from(u8::from(k == i || k == 3 + j))).collect() };
    let one = Deployment { dim: 3, episodes: vec![circle(0, 1)], planes: vec![plane(0, 1)] };
    let three = Deployment {
        dim: 3,
        episodes: vec![circle(0, 1), circle(0, 2), circle(1, 2)],
        planes: vec![plane(0, 1), plane(0, 2), plane(1, 2)],
    };
    let flags: Vec<Vec<bool>> = [&one, &three].iter().map(|d| metrics.covered(&d.episodes.concat()).unwrap()).collect();
    let panels =
        [("one_plane", &one, &flags[0]), ("three_planes", &three, &flags[1])].map(|(label, deployment, covered)| {
            RecordPanel { label: label.into(), deployment, points: metrics.points(), covered }
        });
    let rrd = tmp.path().join("surface.rrd");
    write(&rrd, "surface", &panels).unwrap();
    let shot = screenshot(&rrd);
    assert_no_error_marker(&shot, "surface");
    let half = shot.width / 2;
    let yellow = |x0, x1| shot.matching([250, 220, 40], 60.0, x0, x1).len();
    let grey = |x0, x1| shot.matching([150, 150, 150], 25.0, x0, x1).len();
    let (y_one, y_three) = (yellow(0, half), yellow(half, shot.width));
    assert!(y_one > 50 && grey(0, half) > 200, "the one-plane view: {y_one} yellow, {} grey pixels", grey(0, half));
    assert!(y_three > 2 * y_one, "three planes show {y_three} yellow pixels, one plane {y_one}");
}
