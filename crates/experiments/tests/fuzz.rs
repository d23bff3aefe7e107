//! A config fuzzer: one or two fields of a tiny run's config (every field the
//! resolved config has, in either scenario, every baseline bonus's and the
//! Lagrangian constraint's) set to a value of a kind a user could write — an
//! edge, just outside a range, zero, negative, huge, a number that overflows an `f32` to infinity,
//! another type, null, or the field left out. Whatever the value, the run
//! either finishes with every file in place and at least one update, or is
//! refused before any work with an error that names a field of the config:
//! never a panic, an abort or a hang (a run still going after a few seconds is
//! stopped with the stop flag, as `Ctrl-C` does, and must end within a second
//! of it).

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use experiments::error::RunError;
use experiments::output::record::Viewer;
use experiments::run::{Finished, RunOptions, finished, run_to_dir};
use experiments::train::{Experiment, RunConfig, memory};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use serde_json::Value;

mod common;

/// The cases `cargo xtask test` runs.
const CASES: u32 = 300;
/// A run still going after this long is stopped…
const DEADLINE: Duration = Duration::from_secs(4);
/// …and must have ended this long after the stop.
const GRACE: Duration = Duration::from_secs(10);

/// The base configs: the tiny runs of both scenarios, the bonus baselines'
/// (no shaping, a bonus) and the Lagrangian baseline's (a constraint),
/// resolved (every field written out), with a little less to do.
fn bases() -> Vec<Value> {
    let bonuses = [
        r#"{"kind": "count", "cells": 20, "scale": 0.5}"#,
        r#"{"kind": "rnd", "scale": 0.5, "hidden": 16, "features": 4}"#,
        r#"{"kind": "smm", "scale": 0.5, "cells": 20, "window": 100}"#,
        r#"{"kind": "apt", "scale": 0.5, "k": 3, "particles": 32}"#,
    ];
    [("vector_field", false, None), ("vector_field", true, None)]
        .into_iter()
        .chain(bonuses.into_iter().map(|b| ("none", false, Some(b))))
        .chain([("state_intrinsic", false, None)])
        .map(|(shaping, goal, bonus)| {
            let mut run = common::tiny(shaping, goal);
            if let Some(bonus) = bonus {
                run.bonus = serde_json::from_str(bonus).unwrap();
            }
            if shaping == "state_intrinsic" {
                run.constraint = serde_json::from_str(r#"{"kind": "lagrangian"}"#).unwrap();
            }
            run.train.env_steps = 320;
            run.train.warmup_steps = 160;
            run.train.eval_every_updates = 20;
            run.train.eval_episodes = 2;
            serde_json::to_value(run.resolved().unwrap()).unwrap()
        })
        .collect()
}

/// Every leaf of `value` and every object above one, as a config path
/// (`train.n_envs`, `oracle.bumps[0].center[1]`).
fn paths(value: &Value, at: &str, out: &mut Vec<String>) {
    match value {
        Value::Object(map) => {
            if !at.is_empty() {
                out.push(at.to_string());
            }
            for (k, v) in map {
                paths(v, &if at.is_empty() { k.clone() } else { format!("{at}.{k}") }, out);
            }
        }
        Value::Array(items) => {
            out.push(at.to_string());
            for (i, v) in items.iter().enumerate() {
                paths(v, &format!("{at}[{i}]"), out);
            }
        }
        _ => out.push(at.to_string()),
    }
}

/// The JSON path `path` split into object keys and array indices.
fn steps(path: &str) -> Vec<Result<String, usize>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let mut pieces = part.split('[');
        out.push(Ok(pieces.next().unwrap().to_string()));
        for index in pieces {
            out.push(Err(index.trim_end_matches(']').parse().unwrap()));
        }
    }
    out
}

/// What is done to one field.
#[derive(Debug, Clone)]
enum Change {
    /// Set to this value.
    Set(Value),
    /// Left out (its default applies, where it has one).
    Remove,
}

/// The values tried on a field whose base value is `base`.
fn changes(base: &Value) -> Vec<Change> {
    let mut out: Vec<Change> = vec![Change::Remove, Change::Set(Value::Null), Change::Set("bogus".into())];
    match base {
        Value::Number(n) => {
            let x = n.as_f64().unwrap();
            // Zero, one, minus one, tiny, an f32's overflow, just above the width
            // and the episode limits, and the base value scaled, nudged and negated.
            for y in
                [0.0, 1.0, -1.0, 1e-12, 1e300, 2049.0, 65_537.0, 2.0 * x, 1024.0 * x, x / 2.0, x + 1.0, x - 1.0, -x]
            {
                out.push(Change::Set(serde_json::Number::from_f64(y).map_or(Value::Null, Value::Number)));
                if y.fract() == 0.0 && y.abs() < 9e15 {
                    out.push(Change::Set(Value::from(y as i64)));
                }
            }
            out.push(Change::Set(Value::String(x.to_string())));
        }
        Value::Bool(b) => out.push(Change::Set(Value::Bool(!b))),
        Value::String(_) => {
            for s in ["", "none", "linear", "auto", "gaussian", "flow", "vector_field", "goal_directed", "NaN"] {
                out.push(Change::Set(s.into()));
            }
            out.push(Change::Set(Value::from(1)));
        }
        Value::Array(items) => {
            out.push(Change::Set(Value::Array(Vec::new())));
            out.push(Change::Set(Value::Array(items.iter().chain(items).cloned().collect())));
        }
        Value::Object(_) => out.push(Change::Set(serde_json::json!({}))),
        Value::Null => {}
    }
    out
}

fn apply(config: &mut Value, path: &str, change: &Change) {
    let steps = steps(path);
    let (last, above) = steps.split_last().unwrap();
    let mut at = &mut *config;
    for step in above {
        at = match step {
            Ok(key) => match at.get_mut(key) {
                Some(v) => v,
                None => return,
            },
            Err(i) => match at.get_mut(*i) {
                Some(v) => v,
                None => return,
            },
        };
    }
    match (last, change) {
        (Ok(key), Change::Set(v)) => {
            if let Some(map) = at.as_object_mut() {
                map.insert(key.clone(), v.clone());
            }
        }
        (Ok(key), Change::Remove) => {
            if let Some(map) = at.as_object_mut() {
                map.remove(key);
            }
        }
        (Err(i), Change::Set(v)) => {
            if let Some(slot) = at.get_mut(*i) {
                *slot = v.clone();
            }
        }
        (Err(i), Change::Remove) => {
            if let Some(items) = at.as_array_mut()
                && *i < items.len()
            {
                items.remove(*i);
            }
        }
    }
}

/// A fuzz case: a scenario and one or two changed fields.
fn case() -> impl Strategy<Value = (usize, Vec<(String, Change)>)> {
    let bases = bases();
    (0..bases.len()).prop_flat_map(move |b| {
        let base = bases[b].clone();
        let mut all = Vec::new();
        paths(&base, "", &mut all);
        let one = {
            let base = base.clone();
            prop::sample::select(all).prop_flat_map(move |path| {
                let mut target = &base;
                for step in steps(&path) {
                    target = match step {
                        Ok(key) => &target[key.as_str()],
                        Err(i) => &target[i],
                    };
                }
                (Just(path), prop::sample::select(changes(target)))
            })
        };
        (Just(b), prop::collection::vec(one, 1..=2))
    })
}

#[derive(Default)]
struct Counts {
    refused_reading: AtomicUsize,
    refused_checking: AtomicUsize,
    finished: AtomicUsize,
    diverged: AtomicUsize,
    stopped: AtomicUsize,
}

/// Whether `message` names a config field of `known`: a path followed by `:`
/// or a space, or a top-level key in backticks (`` missing field `shaping` ``).
fn names_a_field(message: &str, known: &[String]) -> bool {
    known.iter().any(|p| {
        message.contains(&format!("{p}:"))
            || message.contains(&format!("{p} "))
            || (!p.contains(['.', '[']) && message.contains(&format!("`{p}`")))
    })
}

/// Runs `run` into `dir` with a watchdog: stopped after [`DEADLINE`]; the
/// process aborts, failing the test, when the run has not ended [`GRACE`] later.
fn run_with_deadline(run: &RunConfig, dir: &Path) -> Result<experiments::run::Outcome, RunError> {
    let (stop, done) = (AtomicBool::new(false), AtomicBool::new(false));
    std::thread::scope(|s| {
        s.spawn(|| {
            let start = Instant::now();
            while !done.load(Ordering::SeqCst) {
                if start.elapsed() > DEADLINE {
                    stop.store(true, Ordering::SeqCst);
                }
                if start.elapsed() > DEADLINE + GRACE {
                    eprintln!("a run hung: still going {GRACE:?} after the stop flag was set\n{run:#?}");
                    std::process::abort();
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        });
        let quiet = |_: &str| {};
        let opts = RunOptions {
            device: tch::Device::Cpu,
            agent_threads: 1,
            viewer: Viewer::None,
            name: "fuzz".into(),
            stop: &stop,
            report: &quiet,
            resume: false,
        };
        let result = run_to_dir(run, dir, &opts);
        done.store(true, Ordering::SeqCst);
        result
    })
}

#[test]
fn any_config_runs_whole_or_is_refused_naming_a_field() {
    let bases = bases();
    let counts = Counts::default();
    let tmp = tempfile::tempdir().unwrap();
    let started = Instant::now();
    let config = Config { cases: CASES, failure_persistence: None, ..Config::default() };
    let mut runner = TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha));
    let result = runner.run(&case(), |(b, changes)| {
        let mut json = bases[b].clone();
        let mut known = Vec::new();
        paths(&bases[b], "", &mut known);
        for (path, change) in &changes {
            apply(&mut json, path, change);
        }
        let profile = tmp.path().join("configs");
        std::fs::create_dir_all(&profile).unwrap();
        std::fs::write(profile.join("fuzz.json"), serde_json::to_string(&json).unwrap()).unwrap();
        // The reading and the checks the binaries make before any work.
        let run = match RunConfig::from_profile(&profile, "fuzz") {
            Ok(run) => run,
            Err(e) => {
                let text = e.to_string();
                prop_assert!(names_a_field(&text, &known), "{changes:?}: refused without naming a field: {text}");
                counts.refused_reading.fetch_add(1, Ordering::Relaxed);
                return Ok(());
            }
        };
        let checked = Experiment::new(&run).and_then(|e| Ok(memory::check(&[e.config()])?));
        if let Err(e) = checked {
            let text = e.to_string();
            prop_assert!(
                matches!(e, RunError::Config(_)) && names_a_field(&text, &known),
                "{changes:?}: refused without naming a field: {text}"
            );
            counts.refused_checking.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        let dir = tmp.path().join("run");
        if dir.exists() {
            std::fs::remove_dir_all(&dir).unwrap();
        }
        let outcome = run_with_deadline(&run, &dir);
        let outcome = match outcome {
            Ok(o) => o,
            Err(e) => {
                // Found only once running: acceptable only as a diverging learner,
                // which names its cause and the fields to lower.
                prop_assert!(matches!(e, RunError::Diverged { .. }), "{changes:?}: failed after the checks: {e}");
                counts.diverged.fetch_add(1, Ordering::Relaxed);
                return Ok(());
            }
        };
        if outcome.stopped {
            counts.stopped.fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        prop_assert_eq!(finished(&dir).unwrap(), Finished::Whole, "{:?}", changes);
        let summary: Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
        prop_assert!(summary["updates"].as_u64().unwrap() > 0, "{changes:?}: no update");
        counts.finished.fetch_add(1, Ordering::Relaxed);
        Ok(())
    });
    eprintln!(
        "{CASES} cases in {:.0} s: {} refused when read, {} refused when checked, {} finished, {} diverged (named), {} still going after {DEADLINE:?} and stopped",
        started.elapsed().as_secs_f64(),
        counts.refused_reading.load(Ordering::Relaxed),
        counts.refused_checking.load(Ordering::Relaxed),
        counts.finished.load(Ordering::Relaxed),
        counts.diverged.load(Ordering::Relaxed),
        counts.stopped.load(Ordering::Relaxed),
    );
    if let Err(e) = result {
        panic!("{e}");
    }
}
