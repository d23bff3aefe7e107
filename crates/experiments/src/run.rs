//! One run end to end, written to its directory ([`crate::rundir`] has the
//! layout): train with a progress bar, checkpoint at every evaluation, evaluate
//! the frozen policy on both dynamics, deterministically and with sampled actions,
//! and write the metrics, trajectories, figures and Rerun recording. Every file
//! goes through the atomic writer of [`crate::rundir`].

use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use boxworld::{Dynamics, TaskConfig};
use glam::Vec2;
use indicatif::{ProgressBar, ProgressStyle};
use sac_flow::{Sac, UpdateStats};

use crate::figures::{self, Panel};
use crate::metrics::Summary;
use crate::record::{Recorder, Viewer};
use crate::rundir::{RunDir, replace_dir, write_atomic};
use crate::scene::Scene;
use crate::train::{EvalPoint, EvalPolicy, Evaluation, Observer, RunConfig, RunError, evaluate, train};

/// How to run.
pub struct RunOptions<'a> {
    /// Where the learner computes.
    pub device: tch::Device,
    /// Where the recording streams besides its file.
    pub viewer: Viewer,
    /// The recording's name (for example `pure-exploration/vector-field/seed-0`).
    pub name: String,
    /// Set (by a `Ctrl-C` handler) to stop at the next batch step.
    pub stop: &'a AtomicBool,
    /// Draw a progress bar (hidden anyway when stderr is not a terminal).
    pub progress: bool,
}

/// What a finished (or stopped) run produced, for comparison figures.
pub struct Outcome {
    /// The static picture of the run.
    pub scene: Scene,
    /// The training curve.
    pub curve: Vec<EvalPoint>,
    /// The final evaluations on the simulator and the "real" dynamics (empty when
    /// stopped).
    pub evaluations: Vec<(&'static str, Evaluation)>,
    /// Whether the run was stopped before the end of its schedule.
    pub stopped: bool,
    /// Wall time of the run.
    pub wall_time: Duration,
}

/// Saves the learner as the checkpoint folder `dir`, replacing the previous one
/// in a single step.
pub fn checkpoint(sac: &Sac, dir: &Path) -> Result<(), RunError> {
    replace_dir(dir, |tmp| Ok(sac.save(tmp)?))
}

/// The training curve as CSV.
pub fn curve_csv(curve: &[EvalPoint]) -> String {
    let mut csv = String::from(
        "updates,env_steps,coverage,parking_index,unsafe_rate,tangential_speed_abs,normal_speed_abs,success_rate,steps_to_goal,in_band_before_goal\n",
    );
    let opt = |x: Option<f64>| x.map_or(String::new(), |x| x.to_string());
    for p in curve {
        let s = &p.summary;
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{}",
            p.updates,
            p.env_steps,
            s.coverage,
            opt(s.parking_index),
            s.unsafe_rate,
            opt(s.tangential_speed_abs),
            opt(s.normal_speed_abs),
            s.success_rate,
            opt(s.steps_to_goal),
            s.in_band_before_goal
        );
    }
    csv
}

/// One line of metrics for the terminal.
pub fn describe(s: &Summary, goal_directed: bool) -> String {
    let opt = |x: Option<f64>, digits: usize| x.map_or("-".into(), |x| format!("{x:.digits$}"));
    let mut line = format!(
        "coverage {:.2}  parking {}  unsafe {:.3}  |v_t| {}",
        s.coverage,
        opt(s.parking_index, 2),
        s.unsafe_rate,
        opt(s.tangential_speed_abs, 3)
    );
    if goal_directed {
        let _ = write!(
            line,
            "  success {:.2}  steps {}  in-band before goal {:.2}",
            s.success_rate,
            opt(s.steps_to_goal, 1),
            s.in_band_before_goal
        );
    }
    line
}

struct DirObserver<'a> {
    dir: &'a RunDir,
    recorder: &'a Recorder,
    bar: ProgressBar,
    stop: &'a AtomicBool,
    curve: Vec<EvalPoint>,
    learning_since: Option<(Instant, u64)>,
    goal_directed: bool,
}

impl Observer for DirObserver<'_> {
    fn step(&mut self, env_steps: usize, updates: u64) {
        self.bar.set_position(env_steps as u64);
        match self.learning_since {
            None if updates > 0 => self.learning_since = Some((Instant::now(), updates)),
            Some((t0, u0)) if updates.is_multiple_of(64) => {
                let rate = (updates - u0) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
                self.bar.set_message(format!("{updates} updates, {rate:.0}/s"));
            }
            _ => {}
        }
    }

    fn stats(&mut self, updates: u64, stats: &UpdateStats) -> Result<(), RunError> {
        self.recorder.training(updates, stats)
    }

    fn eval(&mut self, sac: &Sac, point: &EvalPoint, states: &[Vec<Vec2>]) -> Result<(), RunError> {
        self.recorder.eval_point(point, states)?;
        self.curve.push(*point);
        write_atomic(&self.dir.train_metrics(), curve_csv(&self.curve))?;
        checkpoint(sac, &self.dir.checkpoint("latest"))?;
        let line = format!(
            "   updates {:>6}  env steps {:>7}  {}  ({:.0} s, ETA {:.0} s)",
            point.updates,
            point.env_steps,
            describe(&point.summary, self.goal_directed),
            self.bar.elapsed().as_secs_f64(),
            self.bar.eta().as_secs_f64()
        );
        self.bar.suspend(|| eprintln!("{line}"));
        Ok(())
    }

    fn stop(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// Runs `run` into `dir` (which must not hold another run: the caller decides
/// about `--force`). The configuration is resolved and checked before anything
/// is written; `config.json` holds the resolved value.
pub fn run_to_dir(run: &RunConfig, dir: &Path, opts: &RunOptions<'_>) -> Result<Outcome, RunError> {
    let start = Instant::now();
    let run = &run.clone().resolved()?;
    let goal_directed = matches!(run.env.task, TaskConfig::GoalDirected { .. });
    let dir = &RunDir::create(dir)?;
    write_atomic(&dir.config(), serde_json::to_string_pretty(run)?)?;
    let scene = Scene::new(run, run.record.heat_resolution, run.record.arrows_per_axis)?;
    let recorder = Recorder::create(&opts.name, &dir.recording(), &opts.viewer, &scene)?;

    let bar = if opts.progress { ProgressBar::new(run.train.env_steps as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{elapsed_precise}] {wide_bar:.cyan/blue} {human_pos}/{human_len} env steps ({per_sec}, ETA {eta}) {msg}")
            .expect("the progress template is valid"),
    );
    bar.set_prefix(opts.name.clone());
    let mut observer = DirObserver {
        dir,
        recorder: &recorder,
        bar,
        stop: opts.stop,
        curve: Vec::new(),
        learning_since: None,
        goal_directed,
    };
    let trained = train(run, opts.device, &mut observer)?;
    let DirObserver { bar, curve, .. } = observer;
    bar.finish_and_clear();
    write_atomic(&dir.train_metrics(), curve_csv(&curve))?;

    if trained.stopped {
        checkpoint(&trained.sac, &dir.checkpoint("latest"))?;
        let note = serde_json::json!({ "interrupted": true, "updates": trained.sac.updates(), "env_steps": trained.env_steps, "wall_time_s": start.elapsed().as_secs_f64() });
        write_atomic(&dir.summary(), serde_json::to_string_pretty(&note)?)?;
        finish(recorder)?;
        return Ok(Outcome { scene, curve, evaluations: Vec::new(), stopped: true, wall_time: start.elapsed() });
    }

    checkpoint(&trained.sac, &dir.checkpoint("final"))?;
    let latest = dir.checkpoint("latest");
    if latest.exists() {
        std::fs::remove_dir_all(&latest).map_err(|e| RunError::io(&latest, e))?;
    }
    let oracle = run.oracle.build()?;
    let shaping = run.shaping.build(2)?;
    let mut csv = String::from(
        "policy,dynamics,episode,step,x,y,x_next,y_next,reward_base,reward_shaping,terminated,truncated\n",
    );
    let mut summaries = serde_json::Map::new();
    let mut stochastic = serde_json::Map::new();
    let mut evaluations = Vec::new();
    // Deterministic first: the stochastic evaluations draw from libtorch's generator.
    for policy in [EvalPolicy::Deterministic, EvalPolicy::Stochastic] {
        let p = policy.name();
        for (name, dynamics) in [("simulator", Dynamics::Simulator), ("real", Dynamics::Real)] {
            let evaluation = evaluate(run, &trained.sac, dynamics, policy)?;
            for (ep, (traj, metrics)) in evaluation.states.iter().zip(&evaluation.episodes).enumerate() {
                for (k, w) in traj.windows(2).enumerate() {
                    let (s, sn): (Vec2, Vec2) = (w[0], w[1]);
                    let (base, _) = run.env.task.base_reward(s, sn);
                    let last = k + 2 == traj.len();
                    let (term, trunc) = (
                        last && metrics.reached_goal,
                        last && !metrics.reached_goal && traj.len() > run.env.horizon as usize,
                    );
                    let _ = writeln!(
                        csv,
                        "{p},{name},{ep},{k},{},{},{},{},{base},{},{},{}",
                        s.x,
                        s.y,
                        sn.x,
                        sn.y,
                        shaping.reward_2d(&oracle, s, sn),
                        term as u8,
                        trunc as u8
                    );
                }
            }
            eprintln!("   {name}, {}: {}", policy.name(), describe(&evaluation.summary, goal_directed));
            match policy {
                EvalPolicy::Deterministic => {
                    recorder.evaluation(trained.sac.updates(), name, &evaluation.states)?;
                    summaries.insert(name.into(), serde_json::to_value(evaluation.summary)?);
                    evaluations.push((name, evaluation));
                }
                EvalPolicy::Stochastic => {
                    stochastic.insert(name.into(), serde_json::to_value(evaluation.summary)?);
                }
            }
        }
    }
    summaries.insert("stochastic".into(), stochastic.into());
    write_atomic(&dir.trajectories(), csv)?;

    let maps: Vec<(&str, &[Vec<Vec2>])> = evaluations.iter().map(|(name, e)| (*name, e.states.as_slice())).collect();
    figures::visitation(&dir.figure("visitation.png"), &scene, &maps)?;
    let label = opts.name.as_str();
    let panel = Panel { label, scene: &scene, states: &evaluations[0].1.states, curve: &curve };
    figures::training_curves(&dir.figure("training.png"), &[panel], goal_directed)?;

    summaries.insert("updates".into(), trained.sac.updates().into());
    summaries.insert("alpha".into(), trained.sac.alpha().into());
    summaries.insert("env_steps".into(), trained.env_steps.into());
    summaries.insert("wall_time_s".into(), start.elapsed().as_secs_f64().into());
    write_atomic(&dir.summary(), serde_json::to_string_pretty(&summaries)?)?;
    finish(recorder)?;
    Ok(Outcome { scene, curve, evaluations, stopped: false, wall_time: start.elapsed() })
}

/// Finishes the recording, showing a viewer's warning if there is one.
fn finish(recorder: Recorder) -> Result<(), RunError> {
    if let Some(warning) = recorder.finish()? {
        eprintln!("warning: {warning}; the .rrd file has all of it");
    }
    Ok(())
}
