//! Fault injection: what a run finds in its folder when something outside it
//! went wrong — a checkpoint file deleted, cut short or changed, a finished run
//! missing a file, temporary files left by a kill — is either completed exactly
//! or refused with an error naming the file, never continued as a different run.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};

use experiments::error::RunError;
use experiments::run::{Finished, Progress, Report, RunOptions, finished, run_to_dir};
use experiments::train::RunConfig;

mod common;
use common::{StopAfter, copy_dir, tiny};

fn options<'a>(stop: &'a AtomicBool, report: &'a dyn Report, resume: bool) -> RunOptions<'a> {
    common::options("faults", stop, report, resume)
}

/// Every file of a folder with its bytes, by name.
fn contents(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files: Vec<_> = common::walk(dir)
        .into_iter()
        .filter(|p| p.is_file())
        .map(|p| (p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap()))
        .collect();
    files.sort();
    files
}

/// What is done to one file of a checkpoint.
#[derive(Debug, Clone, Copy)]
enum Damage {
    Deleted,
    CutShort,
    /// One byte changed, the size kept.
    Changed,
}

fn damage(file: &Path, how: Damage) {
    match how {
        Damage::Deleted => std::fs::remove_file(file).unwrap(),
        Damage::CutShort => {
            let bytes = std::fs::read(file).unwrap();
            std::fs::write(file, &bytes[..bytes.len() / 2]).unwrap();
        }
        Damage::Changed => {
            let mut bytes = std::fs::read(file).unwrap();
            let k = bytes.len() / 2;
            bytes[k] = if bytes[k] == b'0' { b'1' } else { b'0' };
            std::fs::write(file, &bytes).unwrap();
        }
    }
}

/// Damages each file of the checkpoint `name` of the run in `original` in each
/// way, one at a time in a copy, and resumes the copy: each must be refused
/// before any work, naming the file, with the copy left as it was.
fn every_damage_is_refused(run: &RunConfig, original: &Path, name: &str) {
    let checkpoint = original.join("checkpoints").join(name);
    let mut files: Vec<String> = std::fs::read_dir(&checkpoint)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    // The networks, the optimisers, the learner's counters, the replay buffer, the
    // driver's state, the wall time and the manifest itself.
    assert_eq!(files.len(), 13, "{files:?}");
    let tmp = tempfile::tempdir().unwrap();
    let (stop, quiet) = (AtomicBool::new(false), |_: &str| {});
    for file in &files {
        for how in [Damage::Deleted, Damage::CutShort, Damage::Changed] {
            let copy = tmp.path().join(format!("{file}-{how:?}"));
            copy_dir(original, &copy);
            damage(&copy.join("checkpoints").join(name).join(file), how);
            let before = contents(&copy);
            let err = run_to_dir(run, &copy, &options(&stop, &quiet, true))
                .err()
                .unwrap_or_else(|| panic!("{name}/{file} {how:?}: the run went on"));
            let text = err.to_string();
            assert!(matches!(err, RunError::Checkpoint { .. }), "{name}/{file} {how:?}: {text}");
            // A changed byte of the manifest may be one of a hash's digits, which
            // makes that file differ from what the manifest records.
            let named = text.contains(file.as_str()) || (file == "manifest.json" && text.contains("manifest.json"));
            assert!(named && text.contains(name), "{name}/{file} {how:?}: {text}");
            assert_eq!(contents(&copy), before, "{name}/{file} {how:?}: the refused resume changed the folder");
        }
    }
}

#[test]
fn a_checkpoint_file_deleted_cut_short_or_changed_is_refused_naming_it() {
    let run = tiny("vector_field", false);
    let tmp = tempfile::tempdir().unwrap();
    // Stopped part-way: continued from checkpoints/latest.
    let stopped = tmp.path().join("stopped");
    let stop = AtomicBool::new(false);
    let report = StopAfter { stop: &stop, after: 20 };
    assert!(run_to_dir(&run, &stopped, &options(&stop, &report, false)).unwrap().stopped);
    every_damage_is_refused(&run, &stopped, "latest");
    // Finished: completed from checkpoints/final.
    let done = tmp.path().join("done");
    let (stop, quiet) = (AtomicBool::new(false), |_: &str| {});
    assert!(!run_to_dir(&run, &done, &options(&stop, &quiet, false)).unwrap().stopped);
    assert_eq!(finished(&done).unwrap(), Finished::Whole);
    every_damage_is_refused(&run, &done, "final");
    // And the undamaged ones continue.
    assert!(!run_to_dir(&run, &stopped, &options(&stop, &quiet, true)).unwrap().stopped);
}

/// The files of a run that must match, with the wall times left out: the
/// summary's, and the checkpoint's `time.json` (with its line of the manifest).
fn results(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files = contents(dir);
    files.retain(|(name, _)| name.file_name().is_none_or(|n| n != "time.json"));
    for (name, bytes) in &mut files {
        if name == Path::new("summary.json") {
            let mut summary: serde_json::Value = serde_json::from_slice(bytes).unwrap();
            summary.as_object_mut().unwrap().remove("wall_time_s");
            *bytes = serde_json::to_vec(&summary).unwrap();
        }
        if name.file_name().is_some_and(|n| n == "manifest.json") {
            let mut manifest: serde_json::Value = serde_json::from_slice(bytes).unwrap();
            assert!(manifest["files"].as_object_mut().unwrap().remove("time.json").is_some(), "{name:?}");
            *bytes = serde_json::to_vec(&manifest).unwrap();
        }
    }
    // The recording holds wall-clock times, and the figures are drawn from the same
    // numbers as the CSV files; both are checked to exist.
    files.retain(|(name, _)| name.extension().is_none_or(|e| e != "rrd" && e != "png"));
    files
}

/// A finished run that lost a file it owns is not called finished by
/// `--resume`: every file is made again from its final checkpoint, equal to
/// what the run wrote; what a killed process left under a temporary name in a
/// whole finished run is removed, and the run is kept.
#[test]
fn a_finished_run_missing_a_file_is_completed_and_a_whole_one_loses_its_temporaries() {
    let mut run = tiny("vector_field", false);
    // The seed comes from the command line.
    run.train.seed = 0;
    let tmp = tempfile::tempdir().unwrap();
    let configs = tmp.path().join("configs");
    std::fs::create_dir_all(configs.join("default/tiny")).unwrap();
    std::fs::write(configs.join("default/tiny/vector-field.json"), serde_json::to_string(&run).unwrap()).unwrap();
    let out = tmp.path().join("runs");
    let reproduce = |resume: bool| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"));
        cmd.args(["tiny", "--design", "vector-field", "--first-seed", "3", "--configs"])
            .arg(&configs)
            .arg("--out")
            .arg(&out);
        if resume {
            cmd.arg("--resume");
        }
        let out = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(out.status.success(), "{err}");
        err
    };
    reproduce(false);
    let dir = out.join("tiny/vector-field/seed-3");
    let reference = results(&dir);
    for lost in [
        "recording.rrd",
        "figures/training.png",
        "figures/visitation.png",
        "eval/trajectories.csv",
        "train_metrics.csv",
    ] {
        std::fs::remove_file(dir.join(lost)).unwrap();
        assert_eq!(finished(&dir).unwrap(), Finished::Missing(vec![lost.to_string()]));
        let err = reproduce(true);
        assert!(err.contains(&format!("finished, but {lost} missing")), "{err}");
        assert!(dir.join(lost).is_file(), "{lost} was not made again\n{err}");
        assert_eq!(results(&dir), reference, "{lost} made again differs");
    }
    // Temporary names, as the atomic writer and the checkpoint writer make them.
    std::fs::write(dir.join(".summary.a1b2c3.json"), "{").unwrap();
    std::fs::create_dir(dir.join("checkpoints/.latest.x1y2z3")).unwrap();
    let err = reproduce(true);
    assert!(err.contains("kept"), "{err}");
    assert!(!dir.join(".summary.a1b2c3.json").exists() && !dir.join("checkpoints/.latest.x1y2z3").exists());
    assert_eq!(results(&dir), reference);
}

/// A finished run whose final checkpoint is damaged can be neither kept as
/// whole nor completed: `--resume` says so before any work, naming the file.
#[test]
fn a_finished_run_with_a_damaged_final_checkpoint_is_refused_before_any_work() {
    let run = tiny("vector_field", false);
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("seed-3");
    let (stop, quiet) = (AtomicBool::new(false), |_: &str| {});
    run_to_dir(&run, &dir, &options(&stop, &quiet, false)).unwrap();
    damage(&dir.join("checkpoints/final/critic.adam.safetensors"), Damage::CutShort);
    let err = finished(&dir).unwrap_err().to_string();
    assert!(err.contains("critic.adam.safetensors") && err.contains("cut short"), "{err}");
}

/// Stops the run once training has ended: during its final evaluation.
struct StopAtEnd<'a>(&'a AtomicBool);

impl Report for StopAtEnd<'_> {
    fn line(&self, _: &str) {}
    fn progress(&self, p: &Progress) {
        if p.finished {
            self.0.store(true, Ordering::SeqCst);
        }
    }
}

/// An evaluation asks for the stop flag at every step: a stop that comes just
/// before a periodic evaluation or the final one gives it up (the run stops
/// with nothing of it written), and `--resume` makes it first, ending with the
/// uninterrupted run's files.
#[test]
fn a_stop_gives_up_an_evaluation_and_the_resumed_run_makes_it_again() {
    let run = tiny("vector_field", false);
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("reference");
    let (never, quiet) = (AtomicBool::new(false), |_: &str| {});
    run_to_dir(&run, &reference, &options(&never, &quiet, false)).unwrap();

    // The first periodic evaluation falls at update 30: the stop comes with the
    // step that reaches it.
    let dir = tmp.path().join("periodic");
    let stop = AtomicBool::new(false);
    let report = StopAfter { stop: &stop, after: 30 };
    let outcome = run_to_dir(&run, &dir, &options(&stop, &report, false)).unwrap();
    assert!(outcome.stopped);
    assert!(outcome.curve.is_empty(), "the evaluation at update 30 was made: {:?}", outcome.curve.len());
    let note: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!((note["interrupted"].as_bool(), note["updates"].as_u64()), (Some(true), Some(30)));
    assert!(!run_to_dir(&run, &dir, &options(&never, &quiet, true)).unwrap().stopped);
    assert_eq!(results(&dir), results(&reference));

    // The final evaluation.
    let dir = tmp.path().join("final");
    let stop = AtomicBool::new(false);
    let report = StopAtEnd(&stop);
    let outcome = run_to_dir(&run, &dir, &options(&stop, &report, false)).unwrap();
    assert!(outcome.stopped && outcome.evaluations.is_empty());
    assert_eq!(finished(&dir).unwrap(), Finished::No);
    assert!(!dir.join("eval/trajectories.csv").exists());
    assert!(!run_to_dir(&run, &dir, &options(&never, &quiet, true)).unwrap().stopped);
    assert_eq!(results(&dir), results(&reference));
}

/// A folder where writes fail once `bytes` are used: a `tmpfs` of that size
/// where this process may mount one (as root), else `RLIMIT_FSIZE` on the
/// child (each file at most `bytes`, `SIGXFSZ` ignored so that the write fails
/// with `EFBIG` instead of killing it).
struct SmallDisk {
    dir: tempfile::TempDir,
    mounted: bool,
}

impl SmallDisk {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let mounted = Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
            .arg(dir.path())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        Self { dir, mounted }
    }

    /// Empties the folder and makes it hold `bytes`.
    fn resize(&self, bytes: u64) {
        for entry in std::fs::read_dir(self.dir.path()).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) }.unwrap();
        }
        self.grow(bytes);
    }

    /// Makes the folder hold `bytes`, keeping what is in it.
    fn grow(&self, bytes: u64) {
        if self.mounted {
            let status = Command::new("mount")
                .args(["-o", &format!("remount,size={bytes}"), "tmpfs"])
                .arg(self.dir.path())
                .status()
                .unwrap();
            assert!(status.success());
        }
    }

    /// `cmd` with the limit applied (`RLIMIT_FSIZE` when there is no tmpfs).
    fn limit(&self, cmd: &mut Command, bytes: u64) {
        if !self.mounted {
            use std::os::unix::process::CommandExt;
            // SAFETY: between fork and exec only async-signal-safe calls are made.
            unsafe {
                cmd.pre_exec(move || {
                    libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                    let limit = libc::rlimit { rlim_cur: bytes, rlim_max: libc::RLIM_INFINITY };
                    if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
        }
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        if self.mounted {
            let _ = Command::new("umount").arg(self.dir.path()).status();
        }
    }
}

/// The disk fills at each point of a run in turn (at a fraction of what the
/// whole run writes): the run either finishes whole, or fails within the time
/// limit naming a path and the operating system's error, never leaving a run
/// that calls itself finished; given room, `--resume` then ends with the
/// uninterrupted run's files.
#[test]
fn a_full_disk_at_any_point_is_an_error_naming_the_file_and_resume_completes_the_run() {
    let mut run = tiny("vector_field", false);
    run.train.seed = 0;
    run.train.checkpoint_every_updates = 20;
    let tmp = tempfile::tempdir().unwrap();
    let configs = tmp.path().join("configs");
    std::fs::create_dir_all(configs.join("default/tiny")).unwrap();
    std::fs::write(configs.join("default/tiny/vector-field.json"), serde_json::to_string(&run).unwrap()).unwrap();
    let disk = SmallDisk::new();
    let reproduce = |out: &Path, resume: bool, limit: Option<u64>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_frontier-reproduce"));
        cmd.args(["tiny", "--design", "vector-field", "--configs"]).arg(&configs).arg("--out").arg(out);
        if resume {
            cmd.arg("--resume");
        }
        if let Some(bytes) = limit {
            disk.limit(&mut cmd, bytes);
        }
        let mut child = cmd.env("RUST_BACKTRACE", "0").stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        let started = std::time::Instant::now();
        while child.try_wait().unwrap().is_none() {
            if started.elapsed() > std::time::Duration::from_secs(120) {
                child.kill().ok();
                child.wait().ok();
                panic!("the run hung with {limit:?} bytes of disk");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let out = child.wait_with_output().unwrap();
        (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let reference = tmp.path().join("reference");
    let (ok, err) = reproduce(&reference, false, None);
    assert!(ok, "{err}");
    let seed = |out: &Path| out.join("tiny/vector-field/seed-0");
    let whole: u64 =
        common::walk(&seed(&reference)).iter().filter(|&p| p.is_file()).map(|p| p.metadata().unwrap().len()).sum();
    // With RLIMIT_FSIZE the limit is per file: the largest file's size stands for the whole.
    let largest = common::walk(&seed(&reference))
        .iter()
        .filter(|&p| p.is_file())
        .map(|p| p.metadata().unwrap().len())
        .max()
        .unwrap();
    let full = if disk.mounted { whole } else { largest };
    let mut failures = 0;
    for eighth in 1..=8 {
        let bytes = full * eighth / 8 + 4096;
        disk.resize(bytes);
        let out = disk.dir.path().join("out");
        let (ok, err) = reproduce(&out, false, Some(bytes));
        if ok {
            assert_eq!(finished(&seed(&out)).unwrap(), Finished::Whole, "{bytes} bytes: {err}");
            continue;
        }
        failures += 1;
        let named = err.contains(&seed(&out).display().to_string());
        let os = err.contains("No space left on device")
            || err.contains("File too large")
            || err.contains("is the disk full");
        assert!(named && os, "{bytes} bytes: the error names no path or no cause:\n{err}");
        assert_eq!(finished(&seed(&out)).unwrap_or(Finished::No), Finished::No, "{bytes} bytes: looks finished\n{err}");
        disk.grow(4 * whole);
        let (ok, err) = reproduce(&out, true, Some(4 * whole));
        assert!(ok, "{bytes} bytes, then room: the resume failed\n{err}");
        assert_eq!(results(&seed(&out)), results(&seed(&reference)), "{bytes} bytes, then room: the files differ");
    }
    assert!(failures >= 4, "only {failures} of 8 sizes ran out of room");
}
