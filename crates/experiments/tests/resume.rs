//! Exact resume: a run killed with SIGKILL at any point, and continued with
//! `--resume`, ends with the files of the uninterrupted run, byte for byte (the
//! summary's wall time aside, which counts every process's kept work); and a
//! resume with another config is refused.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use experiments::train::{RunConfig, TrainConfig};

mod common;
use common::walk;

/// A goal-directed run small enough to finish in seconds, checkpointing often.
fn tiny() -> RunConfig {
    let mut run: RunConfig = serde_json::from_str(
        r#"{"oracle": {"kind": "sum_of_bumps", "bumps": [{"center": [0.5, 0.5], "sigma": 0.08}, {"center": [0.2, 0.8], "sigma": 0.08}]},
            "shaping": {"kind": "vector_field", "u_mid": 0.5, "k_align": 6.0, "k_rot": 3.0},
            "env": {"task": {"kind": "goal_directed"}, "time_embedding": "linear"},
            "learner": {"actor": {"kind": "gaussian", "hidden": 32}, "critic_hidden": 32, "batch_size": 32}}"#,
    )
    .unwrap();
    run.train = TrainConfig {
        n_envs: 4,
        env_steps: 1600,
        warmup_steps: 200,
        updates_per_step: 2,
        eval_every_updates: 100,
        eval_episodes: 4,
        seed: 0,
        lr_schedule: experiments::train::LrSchedule::Linear,
        checkpoint_every_updates: 30,
    };
    run.record.log_every_updates = 25;
    run
}

struct Setup {
    _tmp: tempfile::TempDir,
    configs: PathBuf,
    out: PathBuf,
}

impl Setup {
    fn new(run: &RunConfig) -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let configs = tmp.path().join("configs");
        std::fs::create_dir_all(configs.join("default/tiny")).unwrap();
        std::fs::write(configs.join("default/tiny/vector-field.json"), serde_json::to_string(run).unwrap()).unwrap();
        let out = tmp.path().join("runs");
        Self { _tmp: tmp, configs, out }
    }

    fn dir(&self) -> PathBuf {
        self.out.join("tiny/vector-field/seed-0")
    }

    fn start(&self, resume: bool) -> Child {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"));
        cmd.args(["tiny", "--design", "vector-field", "--configs"]).arg(&self.configs).arg("--out").arg(&self.out);
        if resume {
            cmd.arg("--resume");
        }
        cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap()
    }

    /// Runs to the end (resuming) and returns stderr.
    fn finish(&self, resume: bool) -> String {
        let out = self.start(resume).wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(out.status.success(), "the run failed: {err}");
        err
    }

    /// Starts a run (resuming), waits until `ready` holds for its directory, and
    /// kills it with SIGKILL. Returns whether it was killed (false: it had ended).
    fn kill_when(&self, ready: impl Fn(&Path) -> bool) -> bool {
        let mut child = self.start(true);
        let started = Instant::now();
        loop {
            if ready(&self.dir()) {
                child.kill().unwrap();
                child.wait().unwrap();
                return true;
            }
            if child.try_wait().unwrap().is_some() {
                return false;
            }
            if started.elapsed() >= Duration::from_secs(300) {
                // Not left running when the test fails.
                child.kill().ok();
                child.wait().ok();
                panic!("the condition never held");
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

/// The files that must match, with the summary's wall time left out.
fn results(dir: &Path) -> Vec<(String, String)> {
    let mut summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    summary.as_object_mut().unwrap().remove("wall_time_s");
    vec![
        ("summary.json".into(), serde_json::to_string_pretty(&summary).unwrap()),
        ("train_metrics.csv".into(), std::fs::read_to_string(dir.join("train_metrics.csv")).unwrap()),
        ("eval/trajectories.csv".into(), std::fs::read_to_string(dir.join("eval/trajectories.csv")).unwrap()),
    ]
}

fn updates_in(checkpoint: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(checkpoint.join("sac.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text).ok()?["updates"].as_u64()
}

/// A folder being written under a temporary name in `checkpoints/`.
fn checkpoint_being_written(dir: &Path) -> bool {
    std::fs::read_dir(dir.join("checkpoints"))
        .map(|d| d.flatten().any(|e| e.file_name().to_string_lossy().starts_with(".latest.")))
        .unwrap_or(false)
}

#[test]
fn a_run_killed_anywhere_and_resumed_writes_the_uninterrupted_runs_files() {
    let run = tiny();
    let reference = Setup::new(&run);
    reference.finish(false);
    let expected = results(&reference.dir());

    let s = Setup::new(&run);
    // Killed before its first checkpoint: the resume starts over.
    assert!(s.kill_when(|d| d.join("config.json").exists()));
    // Killed while a checkpoint folder is being written (it is caught under its
    // temporary name), several times, at later and later checkpoints.
    let mut mid_write = 0;
    for _ in 0..40 {
        if mid_write == 3 {
            break;
        }
        let before = updates_in(&s.dir().join("checkpoints/latest")).unwrap_or(0);
        // A checkpoint newer than the last kill's is complete, and the next is being written.
        let killed = s.kill_when(|d| {
            updates_in(&d.join("checkpoints/latest")).unwrap_or(0) > before && checkpoint_being_written(d)
        });
        assert!(killed, "the run ended before a checkpoint write was caught");
        if checkpoint_being_written(&s.dir()) {
            mid_write += 1;
        }
    }
    assert!(mid_write >= 1, "no kill landed during a checkpoint write");
    // Killed between two checkpoints, later in training.
    assert!(s.kill_when(|d| updates_in(&d.join("checkpoints/latest")).is_some_and(|u| u >= 450)));
    // Killed after training, during the final evaluation: before its summary.
    assert!(s.kill_when(|d| d.join("checkpoints/final").exists()), "the run ended before the kill");
    assert!(!s.dir().join("summary.json").exists(), "the kill fell after the run's last word");
    // The wall time of the training the final checkpoint keeps, over the
    // processes above; the summary adds the last process's own.
    let seconds = |path: &Path, key: &str| -> f64 {
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        v[key].as_f64().unwrap_or_else(|| panic!("{} has no {key}", path.display()))
    };
    let trained_in = seconds(&s.dir().join("checkpoints/final/time.json"), "wall_time_s");
    let last = Instant::now();
    let err = s.finish(true);
    let last = last.elapsed().as_secs_f64();
    assert_eq!(results(&s.dir()), expected, "the resumed run differs from the uninterrupted one\n{err}");
    let wall = seconds(&s.dir().join("summary.json"), "wall_time_s");
    assert!(
        trained_in > 0.0 && wall >= trained_in && wall <= trained_in + last,
        "the summary's wall time {wall} s is not the training's {trained_in} s and at most the last process's {last} s"
    );
    // Nothing is left under a temporary name, and the recording is whole: it
    // decodes to its end and logs to every entity the uninterrupted run's does.
    let leftovers: Vec<_> =
        walk(&s.dir()).into_iter().filter(|p| p.file_name().unwrap().to_string_lossy().starts_with('.')).collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    assert_eq!(
        common::recorded_entities(&s.dir().join("recording.rrd")),
        common::recorded_entities(&reference.dir().join("recording.rrd"))
    );
    assert!(s.dir().join("checkpoints/final/state.json").is_file());
    assert!(!s.dir().join("checkpoints/latest").exists());
    // A finished run is kept as it is.
    let summary = std::fs::read(s.dir().join("summary.json")).unwrap();
    let err = s.finish(true);
    assert!(err.contains("finished") && err.contains("kept"), "{err}");
    assert_eq!(std::fs::read(s.dir().join("summary.json")).unwrap(), summary);
}

#[test]
fn a_resume_with_another_config_is_refused_and_names_the_fields() {
    let mut run = tiny();
    run.train.env_steps = 100_000;
    let s = Setup::new(&run);
    assert!(s.kill_when(|d| d.join("checkpoints/latest/state.json").exists()));
    let mut changed = run.clone();
    changed.train.env_steps = 200_000;
    changed.learner.critic_lr = 0.002;
    std::fs::write(s.configs.join("default/tiny/vector-field.json"), serde_json::to_string(&changed).unwrap()).unwrap();
    let out = s.start(true).wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("another config")
            && err.contains("train.env_steps: 100000 in the run, 200000 now")
            && err.contains("learner.critic_lr: ")
            && err.contains(" in the run, 0.002 now"),
        "{err}"
    );
    assert!(s.dir().join("checkpoints/latest/state.json").exists(), "the refused resume touched nothing");
    // --resume and --force do not go together.
    let out = Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"))
        .args(["tiny", "--resume", "--force", "--configs"])
        .arg(&s.configs)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot be used with"));
}

/// `--seeds 2` trains both seeds as one batch. Killed anywhere (between the two
/// seeds' checkpoint writes included, when they stand at different points and
/// resume in separate batches) and resumed, it ends with every seed's files of
/// the seeds trained one at a time (`--separate-seeds`), byte for byte.
/// A finished run is checked against the config like an unfinished one: resumed
/// with another config it is refused, naming the field, and left as it was; with
/// its own config it is kept.
#[test]
fn a_finished_run_resumed_with_another_config_is_refused_and_kept_as_it_was() {
    let run = tiny();
    let s = Setup::new(&run);
    s.finish(false);
    let before = results(&s.dir());
    let mut changed = run.clone();
    changed.shaping =
        serde_json::from_value(serde_json::json!({"kind": "vector_field", "u_mid": 0.5, "k_align": 2.0, "k_rot": 3.0}))
            .unwrap();
    std::fs::write(s.configs.join("default/tiny/vector-field.json"), serde_json::to_string(&changed).unwrap()).unwrap();
    let out = s.start(true).wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("another config") && err.contains("shaping.k_align: 6.0 in the run, 2.0 now"), "{err}");
    assert!(!err.contains("kept"), "{err}");
    assert_eq!(results(&s.dir()), before, "the refused resume changed the finished run");
    std::fs::write(s.configs.join("default/tiny/vector-field.json"), serde_json::to_string(&run).unwrap()).unwrap();
    let err = s.finish(true);
    assert!(err.contains("finished in") && err.contains("kept"), "{err}");
    assert_eq!(results(&s.dir()), before);
}

#[test]
fn a_batch_of_seeds_killed_and_resumed_writes_each_seeds_own_files() {
    let run = tiny();
    let seeds = |s: &Setup, extra: &[&str]| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"));
        cmd.args(["tiny", "--design", "vector-field", "--seeds", "2", "--configs"])
            .arg(&s.configs)
            .arg("--out")
            .arg(&s.out)
            .args(extra);
        cmd.stdout(Stdio::null()).stderr(Stdio::piped());
        cmd
    };
    let seed_dir = |s: &Setup, k: u64| s.out.join(format!("tiny/vector-field/seed-{k}"));
    let reference = Setup::new(&run);
    let out = seeds(&reference, &["--separate-seeds"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let s = Setup::new(&run);
    let (mut kills, mut between) = (0, 0);
    // Four kills at later and later points, then more starts until one kill has
    // fallen between the two seeds' checkpoint writes (at most six).
    for (attempt, threshold) in [60, 200, 330, 480, 0, 0, 0, 0, 0, 0].into_iter().enumerate() {
        if attempt >= 4 && between > 0 {
            break;
        }
        let latest = |k| updates_in(&seed_dir(&s, k).join("checkpoints/latest"));
        // The seeds stand together (one batch) until a kill falls between their writes.
        let together = latest(0) == latest(1);
        let mut child = seeds(&s, &["--resume"]).spawn().unwrap();
        let started = Instant::now();
        loop {
            // Killed once seed 1's checkpoint passes the threshold, or the moment
            // seed 0's has and seed 1's has not (between the two writes).
            let (a, b) = (latest(0), latest(1));
            let apart = a.is_some_and(|u| u >= threshold) && a != b;
            if (threshold > 0 && b.is_some_and(|u| u >= threshold)) || apart {
                child.kill().unwrap();
                child.wait().unwrap();
                kills += 1;
                // Whether the kill fell between the two writes of one batch.
                if together && latest(0) != latest(1) {
                    between += 1;
                }
                break;
            }
            if child.try_wait().unwrap().is_some() {
                break;
            }
            if started.elapsed() >= Duration::from_secs(300) {
                child.kill().ok();
                child.wait().ok();
                panic!("the condition never held");
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    assert!(kills >= 2, "only {kills} kills landed");
    assert!(between >= 1, "no kill fell between the two seeds' checkpoint writes ({kills} kills)");
    let out = seeds(&s, &["--resume"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    for k in 0..2 {
        assert_eq!(results(&seed_dir(&s, k)), results(&seed_dir(&reference, k)), "seed {k} differs\n{err}");
    }
}
