//! The bonuses and the constraint in the driver: every training transition is
//! counted once by the count bonus, every bonus's state and the constraint's
//! multiplier are part of the checkpoint, and a stopped run resumed ends where
//! the uninterrupted one does.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use experiments::run::{Report, RunOptions, run_to_dir};
use experiments::train::RunConfig;

mod common;
use common::StopAfter;

fn options<'a>(stop: &'a AtomicBool, report: &'a dyn Report, resume: bool) -> RunOptions<'a> {
    common::options("bonus", stop, report, resume)
}

/// The run's CSV files and its summary without the wall time.
fn results(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for f in ["train_metrics.csv", "eval/trajectories.csv", "config.json"] {
        out.push((PathBuf::from(f), std::fs::read(dir.join(f)).unwrap()));
    }
    let mut summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    summary.as_object_mut().unwrap().remove("wall_time_s");
    out.push((PathBuf::from("summary.json"), serde_json::to_vec(&summary).unwrap()));
    out
}

/// The tests that train take turns: two learners trained at once in one
/// process (the harness's threads) can differ in their last digits from one
/// run to the next, as the frontier loop's tests found; the binaries train one
/// batch per process.
static TRAINING: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs `run` in `<tmp>/<label>-stopped`, stopped after 30 updates and resumed,
/// and checks that it ends where the uninterrupted run in `reference` did:
/// the same results and the same final driver state.
fn stopped_and_resumed_ends_as(run: &RunConfig, reference: &Path, tmp: &Path, label: &str) {
    let (never, quiet) = (AtomicBool::new(false), |_: &str| {});
    let dir = tmp.join(format!("{label}-stopped"));
    let stop = AtomicBool::new(false);
    let report = StopAfter { stop: &stop, after: 30 };
    assert!(run_to_dir(run, &dir, &options(&stop, &report, false)).unwrap().stopped);
    assert!(!run_to_dir(run, &dir, &options(&never, &quiet, true)).unwrap().stopped);
    assert_eq!(results(&dir), results(reference), "{label}");
    assert_eq!(
        std::fs::read(dir.join("checkpoints/final/state.json")).unwrap(),
        std::fs::read(reference.join("checkpoints/final/state.json")).unwrap(),
        "{label}"
    );
}

/// Runs `plain` (the run of `reference` without `section`) and checks that its
/// critic differs from the reference's, so `section` is what the learner was
/// trained on, and that its `config.json` leaves `section` out.
fn trained_on(section: &str, plain: &RunConfig, reference: &Path, tmp: &Path) {
    let (never, quiet) = (AtomicBool::new(false), |_: &str| {});
    let without = tmp.join(format!("without-{section}"));
    run_to_dir(plain, &without, &options(&never, &quiet, false)).unwrap();
    let critic = |d: &Path| std::fs::read(d.join("checkpoints/final/critic.safetensors")).unwrap();
    assert_ne!(critic(&without), critic(reference), "the critic learned the same values without the {section}");
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(without.join("config.json")).unwrap()).unwrap();
    assert!(config.get(section).is_none(), "no {section}, no `{section}` in config.json");
}

fn count_run() -> RunConfig {
    let mut run = common::tiny("none", false);
    run.bonus = serde_json::from_str(r#"{"kind": "count", "cells": 20, "scale": 0.5}"#).unwrap();
    run
}

#[test]
fn every_transition_is_counted_once_and_a_resumed_run_keeps_the_counts() {
    let _one_at_a_time = TRAINING.lock().unwrap_or_else(|e| e.into_inner());
    let run = count_run();
    let tmp = tempfile::tempdir().unwrap();
    let (never, quiet) = (AtomicBool::new(false), |_: &str| {});
    let reference = tmp.path().join("reference");
    run_to_dir(&run, &reference, &options(&never, &quiet, false)).unwrap();
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(reference.join("checkpoints/final/state.json")).unwrap()).unwrap();
    let visits = state["driver"]["bonus"]["visits"].as_array().expect("the counts are in the checkpoint");
    assert_eq!(visits.len(), 20 * 20);
    let counted: u64 = visits.iter().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(counted, 480, "every one of the run's 480 training transitions, once");
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(reference.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["bonus"]["kind"], "count");

    stopped_and_resumed_ends_as(&run, &reference, tmp.path(), "count");

    // The bonus is what the learner is trained on: without it the run differs.
    let mut plain = run.clone();
    plain.bonus = Default::default();
    trained_on("bonus", &plain, &reference, tmp.path());
}

#[test]
fn rnd_smm_and_apt_runs_stopped_and_resumed_end_where_the_uninterrupted_ones_do() {
    let _one_at_a_time = TRAINING.lock().unwrap_or_else(|e| e.into_inner());
    let kinds = [
        (r#"{"kind": "rnd", "scale": 0.5, "hidden": 16, "features": 4, "lr": 1e-3}"#, "rnd"),
        (r#"{"kind": "smm", "scale": 0.5, "cells": 20, "window": 200}"#, "smm"),
        (r#"{"kind": "apt", "scale": 0.5, "k": 3, "particles": 64}"#, "apt"),
    ];
    let tmp = tempfile::tempdir().unwrap();
    let never = AtomicBool::new(false);
    let quiet = |_: &str| {};
    for (bonus, kind) in kinds {
        let mut run = common::tiny("none", false);
        run.bonus = serde_json::from_str(bonus).unwrap();
        let reference = tmp.path().join(format!("{kind}-reference"));
        run_to_dir(&run, &reference, &options(&never, &quiet, false)).unwrap();
        let state = std::fs::read(reference.join("checkpoints/final/state.json")).unwrap();
        let state: serde_json::Value = serde_json::from_slice(&state).unwrap();
        assert!(state["driver"]["bonus"][kind].is_object(), "{kind}: its state is in the checkpoint");

        stopped_and_resumed_ends_as(&run, &reference, tmp.path(), kind);
    }
}

#[test]
fn the_lagrangian_multiplier_is_checkpointed_and_trains_the_learner() {
    let _one_at_a_time = TRAINING.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = common::tiny("state_intrinsic", false);
    // Every state costs (U > −1), the budget is 0 and the step large: the multiplier grows.
    run.constraint =
        serde_json::from_str(r#"{"kind": "lagrangian", "budget": 0.0, "u_mid": -1.0, "margin": 0.0, "lr": 1.0}"#)
            .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let (never, quiet) = (AtomicBool::new(false), |_: &str| {});
    let reference = tmp.path().join("reference");
    run_to_dir(&run, &reference, &options(&never, &quiet, false)).unwrap();
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(reference.join("checkpoints/final/state.json")).unwrap()).unwrap();
    let lambda = state["driver"]["constraint"]["lambda"].as_f64().expect("the multiplier is in the checkpoint");
    assert!(lambda > 100.0, "one per step of the 120 steps: λ = {lambda}");

    stopped_and_resumed_ends_as(&run, &reference, tmp.path(), "lagrangian");

    // The penalty is what the learner is trained on: without the constraint the critic differs.
    let mut plain = run.clone();
    plain.constraint = Default::default();
    trained_on("constraint", &plain, &reference, tmp.path());
}

#[test]
fn a_bad_bonus_is_refused_naming_its_field() {
    let mut run = count_run();
    run.bonus = serde_json::from_str(r#"{"kind": "count", "cells": 1}"#).unwrap();
    let e = experiments::train::Experiment::new(&run).unwrap_err().to_string();
    assert!(e.contains("bonus.cells"), "{e}");
    let e = serde_json::from_str::<experiments::train::bonus::BonusConfig>(r#"{"kind": "counts"}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("counts"), "{e}");
    // SMM's band must be one the oracle reaches (the tiny run's bump peaks at 1).
    run.bonus = serde_json::from_str(r#"{"kind": "smm", "u_mid": 3.0}"#).unwrap();
    let e = experiments::train::Experiment::new(&run).unwrap_err().to_string();
    assert!(e.contains("bonus.u_mid"), "{e}");
    run.bonus = Default::default();
    run.constraint = serde_json::from_str(r#"{"kind": "lagrangian", "budget": 2.0}"#).unwrap();
    let e = experiments::train::Experiment::new(&run).unwrap_err().to_string();
    assert!(e.contains("constraint.budget"), "{e}");
    // Without shaping, an empty level set is the monitor's level's fault, and named so.
    let mut run = count_run();
    run.oracle = serde_json::from_str(r#"{"kind": "gaussian", "center": [-1.0, 0.5], "sigma": 0.12}"#).unwrap();
    let e = experiments::train::Experiment::new(&run).unwrap_err().to_string();
    assert!(e.contains("env.monitor.u_mid") && e.contains("empty"), "{e}");
}
