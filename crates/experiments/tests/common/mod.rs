//! Helpers shared by the integration tests (each test file uses some of them).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use experiments::output::record::Viewer;
use experiments::run::{Progress, Report, RunOptions};
use experiments::train::{RunConfig, TrainConfig};

/// Stops the run it reports on once `after` updates are done.
pub struct StopAfter<'a> {
    pub stop: &'a AtomicBool,
    pub after: u64,
}

impl Report for StopAfter<'_> {
    fn line(&self, _: &str) {}
    fn progress(&self, p: &Progress) {
        if p.updates >= self.after {
            self.stop.store(true, Ordering::SeqCst);
        }
    }
}

/// The options of a test's run named `name`: on the CPU, one agent thread, no
/// viewer.
pub fn options<'a>(name: &str, stop: &'a AtomicBool, report: &'a dyn Report, resume: bool) -> RunOptions<'a> {
    RunOptions {
        device: tch::Device::Cpu,
        agent_threads: 1,
        viewer: Viewer::None,
        name: name.into(),
        stop,
        report,
        resume,
    }
}

/// Copies the folder `from` to `to`, recursively.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let p = entry.unwrap().path();
        let target = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &target);
        } else {
            std::fs::copy(&p, &target).unwrap();
        }
    }
}

/// Every file and folder under `dir`, depth first.
pub fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        }
        out.push(p);
    }
    out
}

/// A run small enough for a test: a 32-unit Gaussian actor, 480 environment
/// steps on 4 environments, an evaluation of 3 episodes every 30 updates, seed 3;
/// pure exploration on one bump, or goal-directed on two (`goal`).
pub fn tiny(shaping: &str, goal: bool) -> RunConfig {
    let (oracle, task, time) = if goal {
        (
            r#"{"kind": "sum_of_bumps", "bumps": [{"center": [0.5, 0.5], "sigma": 0.08}, {"center": [0.2, 0.8], "sigma": 0.08}]}"#,
            r#"{"kind": "goal_directed"}"#,
            r#""linear""#,
        )
    } else {
        (r#"{"kind": "gaussian", "center": [0.5, 0.5], "sigma": 0.12}"#, r#"{"kind": "pure_exploration"}"#, r#""none""#)
    };
    let mut run: RunConfig = serde_json::from_str(&format!(
        r#"{{"oracle": {oracle}, "shaping": {{"kind": "{shaping}"}}, "env": {{"task": {task}, "time_embedding": {time}}},
            "learner": {{"actor": {{"kind": "gaussian", "hidden": 32}}, "critic_hidden": 32, "batch_size": 32}}}}"#
    ))
    .unwrap();
    run.train = TrainConfig {
        n_envs: 4,
        env_steps: 480,
        warmup_steps: 240,
        updates_per_step: 1,
        eval_every_updates: 30,
        eval_episodes: 3,
        seed: 3,
        lr_schedule: Default::default(),
        checkpoint_every_updates: 0,
    };
    run.record.log_every_updates = 20;
    run
}

/// The entity paths the recording at `path` logs to, each once, sorted (the
/// blueprint's views and containers, whose names are random, left out): it must
/// decode to its end.
pub fn recorded_entities(path: &Path) -> Vec<String> {
    use rerun::external::re_log_encoding::DecoderApp;
    use rerun::external::re_log_types::LogMsg;
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut entities = Vec::new();
    for msg in DecoderApp::decode_eager(file).unwrap() {
        if let LogMsg::ArrowMsg(_, arrow) = msg.unwrap_or_else(|e| panic!("{}: {e}", path.display())) {
            entities.push(rerun::log::Chunk::from_arrow_msg(&arrow).unwrap().entity_path().to_string());
        }
    }
    entities.retain(|e| !e.starts_with("/view/") && !e.starts_with("/container/"));
    entities.sort();
    entities.dedup();
    entities
}
