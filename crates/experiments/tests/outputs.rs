//! What a run leaves behind: the run directory's files, the PNG figures, the Rerun
//! recording's entities, an interrupted run, and the command line's refusals.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use experiments::output::record::{Recorder, Viewer};
use experiments::output::scene::Scene;
use experiments::run::{Progress, Report, RunOptions, run_to_dir};
use experiments::train::{Experiment, RunConfig, train};

mod common;
use common::{tiny, walk};
use glam::Vec2;
use rerun::external::re_log_types::LogMsg;
use rerun::log::Chunk;

fn no_stop() -> AtomicBool {
    AtomicBool::new(false)
}

/// The entity paths and timeline names of a recording's data messages.
fn entities_and_timelines(msgs: &[LogMsg]) -> (Vec<String>, Vec<String>) {
    let (mut entities, mut timelines) = (Vec::new(), Vec::new());
    for msg in msgs {
        if let LogMsg::ArrowMsg(_, arrow) = msg {
            let chunk = Chunk::from_arrow_msg(arrow).unwrap();
            entities.push(chunk.entity_path().to_string());
            timelines.extend(chunk.timelines().keys().map(|t| t.to_string()));
        }
    }
    entities.sort();
    entities.dedup();
    timelines.sort();
    timelines.dedup();
    (entities, timelines)
}

#[test]
fn the_recording_holds_the_scene_training_scalars_and_visitations() {
    let experiment = Experiment::new(&tiny("vector_field", true)).unwrap();
    let (rec, storage) = rerun::RecordingStreamBuilder::new("frontier-test").memory().unwrap();
    let scene = Scene::new(&experiment, 64, 8).unwrap();
    let recorder = Recorder::from_stream(rec, &scene).unwrap();
    struct Log<'a>(&'a Recorder);
    impl experiments::train::Observer for Log<'_> {
        fn stats(&mut self, updates: u64, stats: &sac_flow::UpdateStats) -> Result<(), experiments::train::RunError> {
            self.0.training(updates, stats)
        }
        fn eval(
            &mut self,
            p: &experiments::train::EvalPoint,
            states: &[Vec<glam::Vec2>],
        ) -> Result<(), experiments::train::RunError> {
            self.0.eval_point(p, states)
        }
    }
    let mut trained = train(&experiment, tch::Device::Cpu, &mut Log(&recorder), None).unwrap();
    let evaluation = experiment
        .evaluate(&mut trained.sac, boxworld::Dynamics::Simulator, experiments::train::EvalPolicy::Deterministic)
        .unwrap();
    recorder.evaluation(trained.sac.updates(), "simulator", &evaluation.states).unwrap();
    recorder.finish().unwrap();
    let (entities, timelines) = entities_and_timelines(&storage.take());
    let expected = [
        "/world/u",
        "/world/level_set",
        "/world/band",
        "/world/field",
        "/world/goal",
        "/world/eval/simulator",
        "/world/eval/simulator/agents",
        "/visitation/simulator",
        "/train/critic_loss",
        "/train/alpha",
        "/train/entropy",
        "/eval/unsafe_rate",
        "/eval/success_rate",
        "/eval/in_band_before_goal",
    ];
    for e in expected {
        assert!(entities.iter().any(|x| x == e), "{e} missing from {entities:?}");
    }
    // Only the goal-directed scenario's own metrics.
    for e in ["/eval/coverage", "/eval/parking_index", "/world/eval/real"] {
        assert!(!entities.iter().any(|x| x == e), "{e} is not in this recording: {entities:?}");
    }
    for t in ["update", "step"] {
        assert!(timelines.iter().any(|x| x == t), "timeline {t} missing from {timelines:?}");
    }
}

#[test]
fn the_baseline_has_no_field_arrows() {
    let scene = Scene::new(&Experiment::new(&tiny("state_intrinsic", false)).unwrap(), 32, 8).unwrap();
    assert!(scene.arrows.is_empty() && scene.goal.is_none());
    let scene = Scene::new(&Experiment::new(&tiny("vector_field", false)).unwrap(), 32, 8).unwrap();
    assert_eq!(scene.arrows.len(), 64);
    // On the level set the field points along it: counter-clockwise for W = [[0, 1], [−1, 0]]
    // is ⟨F, e_θ⟩ > 0, and the drawn arrows never reach the next grid point.
    assert!(scene.arrows.iter().all(|(_, f)| f.length() <= 0.9 / 8.0 + 1e-6));
    assert_eq!(scene.level_set.len(), 1);
    assert_eq!(scene.band_edges.len(), 2);
}

fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{} is not a PNG", path.display());
    (u32::from_be_bytes(bytes[16..20].try_into().unwrap()), u32::from_be_bytes(bytes[20..24].try_into().unwrap()))
}

#[test]
fn a_run_writes_every_file_and_nothing_half_written() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("seed-3");
    let stop = no_stop();
    /// What the run reported, in order.
    #[derive(Default)]
    struct Heard {
        lines: std::cell::RefCell<Vec<String>>,
        progress: std::cell::RefCell<Vec<Progress>>,
    }
    impl Report for Heard {
        fn line(&self, line: &str) {
            self.lines.borrow_mut().push(line.to_string());
        }
        fn progress(&self, p: &Progress) {
            self.progress.borrow_mut().push(*p);
        }
    }
    let heard = Heard::default();
    let opts = RunOptions {
        device: tch::Device::Cpu,
        agent_threads: 1,
        viewer: Viewer::None,
        name: "test/vector-field/seed-3".into(),
        stop: &stop,
        report: &heard,
        resume: false,
    };
    let outcome = run_to_dir(&tiny("vector_field", false), &dir, &opts).unwrap();
    assert!(!outcome.stopped);
    assert_eq!(outcome.curve.len(), 2, "(480 − 240)/4 = 60 updates, an evaluation every 30");
    // Progress after each of the 120 batch steps, then once more when training ends;
    // a line per training evaluation and one per final evaluation.
    let progress = heard.progress.take();
    assert_eq!(progress.len(), 121);
    assert!(progress.windows(2).all(|w| w[0].env_steps <= w[1].env_steps && w[0].updates <= w[1].updates));
    let last = progress.last().unwrap();
    assert!(last.finished && !progress[..120].iter().any(|p| p.finished));
    assert_eq!((last.env_steps, last.total, last.updates), (480, 480, 60));
    assert!(progress[59].updates_per_s.is_none() && last.updates_per_s.is_some(), "a rate once learning began");
    let lines = heard.lines.take();
    assert_eq!(lines.len(), 2 + 4, "{lines:?}");
    assert!(lines[0].contains("updates     30") && lines[1].contains("ETA 0 s"), "{lines:?}");
    assert!(lines[2].starts_with("   simulator, deterministic: coverage"), "{lines:?}");
    for file in [
        "config.json",
        "train_metrics.csv",
        "eval/trajectories.csv",
        "summary.json",
        "checkpoints/final/sac.json",
        "recording.rrd",
        "figures/visitation.png",
        "figures/training.png",
    ] {
        assert!(dir.join(file).is_file(), "{file} missing");
    }
    assert!(!dir.join("checkpoints/latest").exists(), "the final checkpoint replaces the latest");
    // What is being written has a hidden temporary name (`.<stem>.XXXXXX.<ext>`, a
    // checkpoint folder `.latest.XXXXXX`): none may be left.
    let leftovers: Vec<_> = walk(&dir)
        .into_iter()
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.') || n.to_string_lossy().contains("partial"))
        })
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // `summary.json` is the last word: written after every other file of the run,
    // so a run that has one is complete (a kill just before it leaves a run that
    // `--resume` finishes).
    let modified = |p: &Path| std::fs::metadata(p).unwrap().modified().unwrap();
    let summary_at = modified(&dir.join("summary.json"));
    for p in walk(&dir).into_iter().filter(|p| p.is_file() && !p.ends_with("summary.json")) {
        assert!(modified(&p) <= summary_at, "{} was written after summary.json", p.display());
    }
    assert_eq!(png_size(&dir.join("figures/visitation.png")), (1200, 600), "simulator and real side by side");
    let curve = std::fs::read_to_string(dir.join("train_metrics.csv")).unwrap();
    assert_eq!(curve.lines().count(), 1 + outcome.curve.len());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["simulator"]["episodes"], 3);
    assert_eq!(summary["stochastic"]["real"]["episodes"], 3);
    assert_eq!(summary["updates"], 60);
    assert!(summary["alpha"].as_f64().unwrap() > 0.0, "the final temperature");
    let csv = std::fs::read_to_string(dir.join("eval/trajectories.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 2 * 3 * 60, "header + 2 policies × 2 dynamics × 3 episodes × 60 steps");
    assert!(csv.starts_with("policy,dynamics,episode,step,"));
    assert!(
        csv.lines().nth(1).unwrap().starts_with("deterministic,simulator,0,0,")
            && csv.lines().last().unwrap().starts_with("stochastic,real,2,59,")
    );
    // The checkpoint loads back and acts like the learner it saved.
    let sac = sac_flow::Sac::load(&dir.join("checkpoints/final"), tch::Device::Cpu).unwrap();
    assert_eq!(sac.updates(), 60);
    let rrd = std::fs::metadata(dir.join("recording.rrd")).unwrap().len();
    assert!(rrd > 10_000, "recording of {rrd} bytes");
}

#[test]
fn a_stopped_run_keeps_its_checkpoint_and_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("seed-0");
    let stop = AtomicBool::new(true);
    let opts = RunOptions {
        device: tch::Device::Cpu,
        agent_threads: 1,
        viewer: Viewer::None,
        name: "stopped".into(),
        stop: &stop,
        report: &|_: &str| {},
        resume: false,
    };
    let outcome = run_to_dir(&tiny("state_intrinsic", false), &dir, &opts).unwrap();
    assert!(outcome.stopped && outcome.evaluations.is_empty());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["interrupted"], true);
    assert!(
        dir.join("checkpoints/latest/sac.json").is_file()
            && dir.join("train_metrics.csv").is_file()
            && dir.join("recording.rrd").is_file()
    );
    assert!(sac_flow::Sac::load(&dir.join("checkpoints/latest"), tch::Device::Cpu).is_ok());
}

#[test]
fn figures_have_the_panel_layout() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = Scene::new(&Experiment::new(&tiny("vector_field", true)).unwrap(), 64, 8).unwrap();
    let states = vec![vec![Vec2::splat(0.1), Vec2::splat(0.3), Vec2::splat(0.9)]];
    let curve =
        [experiments::train::EvalPoint { updates: 10, env_steps: 40, summary: experiments::metrics::summarize(&[]) }];
    let panels = [
        experiments::output::figures::Panel { label: "vector-field", scene: &scene, states: &states, curve: &curve },
        experiments::output::figures::Panel { label: "state-intrinsic", scene: &scene, states: &states, curve: &curve },
    ];
    let path = tmp.path().join("comparison.png");
    experiments::output::figures::comparison(&path, "test", &panels).unwrap();
    // One 400-wide curve panel per metric of the scenario, and above them two maps,
    // square (the box is a square): half the width each, and as tall.
    assert_eq!(scene.scenario.metrics().len(), 4);
    assert_eq!(png_size(&path), (1600, 40 + 800 + 340));
    let path = tmp.path().join("training.png");
    experiments::output::figures::training_curves(&path, &panels[..1]).unwrap();
    assert_eq!(png_size(&path), (1600, 340));
    // Writing into a folder that does not exist is an error, not a panic.
    assert!(experiments::output::figures::training_curves(&tmp.path().join("missing/x.png"), &panels).is_err());
}

#[test]
fn the_command_refuses_to_overwrite_and_names_bad_arguments() {
    let tmp = tempfile::tempdir().unwrap();
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let existing = tmp.path().join("pure-exploration/state-intrinsic/seed-0");
    std::fs::create_dir_all(&existing).unwrap();
    std::fs::write(existing.join("mine.txt"), "a user's file").unwrap();
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"))
            .args(args)
            .arg("--configs")
            .arg(&configs)
            .arg("--out")
            .arg(tmp.path())
            .output()
            .unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (code, err) = run(&["pure-exploration"]);
    assert_ne!(code, Some(0));
    assert!(err.contains("exists: pass --resume") && err.contains("or --force"), "{err}");
    assert!(!tmp.path().join("pure-exploration/vector-field").exists(), "nothing is trained before the refusal");
    assert_eq!(std::fs::read_to_string(existing.join("mine.txt")).unwrap(), "a user's file");
    let (code, err) = run(&["pure-exploration", "--design", "both"]);
    assert!(code != Some(0) && err.contains("--design"), "{err}");
    let (code, err) = run(&["no-such-scenario"]);
    assert!(code != Some(0) && err.contains("no configs for scenario `no-such-scenario`"), "{err}");
    for (args, expected) in [
        (&["../../escape"][..], "expected a plain folder name"),
        (&["pure-exploration", "--profile", "../default"][..], "--profile: expected a plain folder name"),
        (&["pure-exploration", "--seeds", "0"][..], "--seeds: expected 1 to"),
        (&["pure-exploration", "--seeds", "18446744073709551615"][..], "--seeds: expected 1 to"),
        (&["pure-exploration", "--first-seed", "18446744073709551615", "--seeds", "2"][..], "would pass"),
        (&["pure-exploration", "--device", "cuda:x"][..], "cuda:N"),
        (&["pure-exploration", "--device", "cuda:7"][..], "device"),
    ] {
        let (code, err) = run(args);
        assert!(code != Some(0) && err.contains(expected), "{args:?}: {err}");
    }
    assert!(!tmp.path().join("escape").exists() && !tmp.path().parent().unwrap().join("escape").exists());
    let (code, err) = run(&["pure-exploration", "--spawn", "--connect"]);
    assert!(code != Some(0) && err.contains("cannot be used with"), "{err}");
    // No viewer listens on port 9 (discard): an error before any training.
    std::fs::remove_dir_all(&existing).unwrap();
    let (code, err) = run(&["pure-exploration", "--connect", "rerun+http://127.0.0.1:9/proxy"]);
    assert!(code != Some(0) && err.contains("no Rerun viewer listens at rerun+http://127.0.0.1:9/proxy"), "{err}");
    let (code, err) = run(&["pure-exploration", "--connect", "localhost-9876"]);
    assert!(code != Some(0) && err.contains("is not a URL"), "{err}");
    assert!(
        !existing.exists() && !tmp.path().join("pure-exploration/vector-field").exists(),
        "no run directory is created"
    );
}

/// Starts the command on a run far longer than any test waits for (the seed comes
/// from the command line) and returns it once its first checkpoint is in place,
/// with the run's folder.
fn start_long_run(tmp: &Path) -> (std::process::Child, std::path::PathBuf) {
    let configs = tmp.join("configs");
    std::fs::create_dir_all(configs.join("default/long")).unwrap();
    let mut run = tiny("vector_field", false);
    run.train.env_steps = 10_000_000;
    run.train.seed = 0;
    run.train.checkpoint_every_updates = 30;
    std::fs::write(configs.join("default/long/vector-field.json"), serde_json::to_string(&run).unwrap()).unwrap();
    let out = tmp.join("runs");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"))
        .args(["long", "--design", "vector-field", "--configs"])
        .arg(&configs)
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let dir = out.join("long/vector-field/seed-0");
    let started = std::time::Instant::now();
    let mut child = child;
    while !dir.join("checkpoints/latest/state.json").exists() {
        if started.elapsed().as_secs() >= 120 || child.try_wait().unwrap().is_some() {
            // Not left running when the test fails.
            child.kill().ok();
            let out = child.wait_with_output().unwrap();
            panic!("no checkpoint after {:?}: {}", started.elapsed(), String::from_utf8_lossy(&out.stderr));
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    (child, dir)
}

#[test]
fn ctrl_c_stops_the_command_and_keeps_the_checkpoint_and_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let (child, dir) = start_long_run(tmp.path());
    let pid = child.id().to_string();
    assert!(std::process::Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
    let output = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["interrupted"], true);
    let updates = summary["updates"].as_u64().unwrap();
    let sac = sac_flow::Sac::load(&dir.join("checkpoints/latest"), tch::Device::Cpu).unwrap();
    assert_eq!(sac.updates(), updates, "the checkpoint is the learner at the stop");
    assert!(std::fs::read_to_string(dir.join("train_metrics.csv")).unwrap().lines().count() >= 2);
    assert!(dir.join("recording.rrd").is_file());
    let hidden: Vec<_> = walk(&dir)
        .into_iter()
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
        .collect();
    assert!(hidden.is_empty(), "temporary files left: {hidden:?}");
}

/// A second `Ctrl-C` ends the command at once, with status 130 and no panic,
/// whatever the learner is doing; the checkpoint written before stays loadable.
#[test]
fn a_second_ctrl_c_exits_at_once_without_a_panic() {
    use std::io::BufRead as _;
    let tmp = tempfile::tempdir().unwrap();
    let (mut child, dir) = start_long_run(tmp.path());
    let pid = child.id().to_string();
    let interrupt = || assert!(std::process::Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
    // The second signal goes once the first was taken (two signals sent together
    // can arrive as one, which would test the graceful stop instead).
    let (lines, heard) = std::sync::mpsc::channel();
    let stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let reader = std::thread::spawn(move || {
        for line in stderr.lines().map_while(Result::ok) {
            lines.send(line).ok();
        }
    });
    interrupt();
    let mut err = String::new();
    for line in heard.iter() {
        err += &line;
        err.push('\n');
        if line.contains("stopping after this step") {
            interrupt();
            break;
        }
    }
    let status = child.wait().unwrap();
    reader.join().unwrap();
    err.extend(heard.try_iter().map(|l| l + "\n"));
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // The immediate exit, not the graceful stop (which also ends with 130, but
    // after the line "interrupted: …" and the note in summary.json).
    assert!(err.contains("second Ctrl-C: exiting now") && !err.contains("interrupted:"), "{err}");
    sac_flow::Sac::load(&dir.join("checkpoints/latest"), tch::Device::Cpu).unwrap();
}

/// `--force` with a config that cannot run refuses before touching anything, and
/// a seed written into a config is refused rather than silently replaced.
#[test]
fn a_bad_config_is_refused_before_any_folder_is_touched() {
    let tmp = tempfile::tempdir().unwrap();
    let configs = tmp.path().join("configs");
    std::fs::create_dir_all(configs.join("default/bad")).unwrap();
    let out = tmp.path().join("runs");
    let existing = out.join("bad/vector-field/seed-0");
    std::fs::create_dir_all(&existing).unwrap();
    std::fs::write(existing.join("summary.json"), "an old result").unwrap();
    let run = |config: &RunConfig, extra: &[&str]| {
        std::fs::write(configs.join("default/bad/vector-field.json"), serde_json::to_string(config).unwrap()).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"))
            .args(["bad", "--design", "vector-field", "--force", "--configs"])
            .arg(&configs)
            .arg("--out")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let mut bad = tiny("vector_field", false);
    bad.train.seed = 0;
    bad.metrics.coverage_radius = -1.0;
    let (code, err) = run(&bad, &[]);
    assert!(code != Some(0) && err.contains("metrics.coverage_radius: must be a finite number > 0, got -1"), "{err}");
    // The level set is traced before anything starts.
    let mut bad = tiny("vector_field", false);
    bad.train.seed = 0;
    if let shaping::ShapingConfig::VectorField { u_mid, .. } = &mut bad.shaping {
        *u_mid = 2.0;
    }
    let (code, err) = run(&bad, &[]);
    assert!(code != Some(0) && err.contains("shaping.u_mid") && err.contains("empty"), "{err}");
    let mut seeded = tiny("vector_field", false);
    seeded.train.seed = 7;
    let (code, err) = run(&seeded, &[]);
    assert!(code != Some(0) && err.contains("train.seed is 7") && err.contains("--first-seed"), "{err}");
    let (code, err) = run(&bad, &["--seeds", "2"]);
    assert!(code != Some(0) && err.contains("shaping.u_mid"), "{err}");
    assert_eq!(std::fs::read_to_string(existing.join("summary.json")).unwrap(), "an old result");
    assert_eq!(std::fs::read_dir(out.join("bad/vector-field")).unwrap().count(), 1, "nothing was created beside it");
}

/// `--force` keeps the old run until the new one is complete, then replaces it.
#[test]
fn force_replaces_an_old_run_only_once_the_new_one_is_complete() {
    let tmp = tempfile::tempdir().unwrap();
    let configs = tmp.path().join("configs");
    std::fs::create_dir_all(configs.join("default/tiny")).unwrap();
    let mut run = tiny("vector_field", false);
    run.train.seed = 0;
    std::fs::write(configs.join("default/tiny/vector-field.json"), serde_json::to_string(&run).unwrap()).unwrap();
    let out = tmp.path().join("runs");
    let existing = out.join("tiny/vector-field/seed-0");
    std::fs::create_dir_all(&existing).unwrap();
    std::fs::write(existing.join("summary.json"), "an old result").unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"))
        .args(["tiny", "--design", "vector-field", "--force", "--configs"])
        .arg(&configs)
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // While the new run trains (in `seed-0.partial`), the old one stays whole in
    // its place, looked at every few milliseconds until the command ends.
    let partial = out.join("tiny/vector-field/seed-0.partial");
    let (mut looked, mut old_gone) = (0, None);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if partial.exists() {
            looked += 1;
            // The old result, or (once the two are swapped in one step) the new one.
            let text = std::fs::read_to_string(existing.join("summary.json")).unwrap_or_default();
            let new = serde_json::from_str::<serde_json::Value>(&text).is_ok_and(|v| v["updates"] == 60);
            if text != "an old result" && !new {
                old_gone.get_or_insert(looked);
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    };
    assert!(status.success());
    assert!(looked > 10, "the new run was seen training only {looked} times");
    assert_eq!(old_gone, None, "the old run was gone while its replacement was still training");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(existing.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["updates"], 60, "the new run");
    let names: Vec<_> =
        std::fs::read_dir(out.join("tiny/vector-field")).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, ["seed-0"], "no partial or replaced run is left beside it");
    // What `config.json` holds is the resolved run, which loads back as itself.
    let saved: RunConfig =
        serde_json::from_str(&std::fs::read_to_string(existing.join("config.json")).unwrap()).unwrap();
    assert_eq!(saved.clone().resolved().unwrap(), saved);
    assert_eq!(saved.train.seed, 0);
}

/// A design is one file: a new `<design>.json` in a profile's scenario folder is
/// run beside the others by the same command, with no code naming it.
#[test]
fn a_design_is_added_by_writing_one_json_file() {
    let tmp = tempfile::tempdir().unwrap();
    let folder = tmp.path().join("configs/default/tiny");
    std::fs::create_dir_all(&folder).unwrap();
    // What the designs share, and the designs: the shipped one and a new one.
    let mut shared = serde_json::to_value(tiny("vector_field", false)).unwrap();
    shared.as_object_mut().unwrap().remove("shaping");
    shared["train"]["seed"] = 0.into();
    std::fs::write(folder.join("scenario.json"), shared.to_string()).unwrap();
    std::fs::write(folder.join("vector-field.json"), r#"{"shaping": {"kind": "vector_field"}}"#).unwrap();
    std::fs::write(folder.join("rotation-only.json"), r#"{"shaping": {"kind": "vector_field", "k_align": 0.0}}"#)
        .unwrap();
    let out = tmp.path().join("runs");
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"))
        .args(["tiny", "--configs"])
        .arg(tmp.path().join("configs"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{err}");
    // The vector field first, then every other design by name.
    let (vf, new) =
        (err.find("== tiny/vector-field/seed-0").unwrap(), err.find("== tiny/rotation-only/seed-0").unwrap());
    assert!(vf < new, "{err}");
    for design in ["vector-field", "rotation-only"] {
        let dir = out.join("tiny").join(design).join("seed-0");
        let summary = experiments::metrics::SummaryFile::read(&dir.join("summary.json")).unwrap();
        assert_eq!(summary.finished().unwrap().updates, 60, "{design}");
        let config: RunConfig =
            serde_json::from_str(&std::fs::read_to_string(dir.join("config.json")).unwrap()).unwrap();
        let k_align = match config.shaping {
            shaping::ShapingConfig::VectorField { k_align, .. } => k_align,
            other => panic!("{design}: {other:?}"),
        };
        assert_eq!(k_align, if design == "vector-field" { 1.0 } else { 0.0 });
    }
    assert!(out.join("tiny/figures/comparison-seed-0.png").is_file(), "both designs in the seed's figure");
    // A design that is not a file of the folder is refused, naming those that are.
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"))
        .args(["tiny", "--design", "state-intrinsic", "--configs"])
        .arg(tmp.path().join("configs"))
        .arg("--out")
        .arg(tmp.path().join("other"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && err.contains("--design") && err.contains("vector-field, rotation-only"),
        "{err}"
    );
    assert!(!tmp.path().join("other").exists());
}
