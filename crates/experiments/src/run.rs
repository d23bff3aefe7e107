//! One run end to end, written to its directory ([`crate::output::rundir`] has the
//! layout): train, reporting progress, checkpoint on the configured cadence,
//! evaluate the frozen policy on both dynamics, deterministically and with
//! sampled actions, and write the metrics, trajectories, figures and Rerun
//! recording. Every file goes through the atomic writer of [`crate::output::rundir`].
//! A run can be continued from its latest checkpoint ([`RunOptions::resume`]),
//! and then writes the files the uninterrupted run would have written.

use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use boxworld::Dynamics;
use glam::Vec2;
use sac_flow::UpdateStats;

use crate::metrics::{METRICS, OnBothDynamics, RunSummary, Scenario, Summary, SummaryFile};
use crate::output::figures::{self, Panel};
use crate::output::record::{RecordHistory, Recorder, VISITATION_CELLS, Viewer, visit_density};
use crate::output::rundir::{RunDir, write_atomic};
use crate::output::scene::Scene;
use crate::train::checkpoint;
use crate::train::{
    EvalPoint, EvalPolicy, Evaluation, Experiment, Member, Observer, RunConfig, RunError, Snapshot, Trained,
    total_updates, train_batch,
};

/// How to run.
pub struct RunOptions<'a> {
    /// Where the learner computes.
    pub device: tch::Device,
    /// The threads a batch's agents are spread over (at least 1; see
    /// [`sac_flow::Team`]). No number depends on it.
    pub agent_threads: usize,
    /// Where the recording streams besides its file.
    pub viewer: Viewer,
    /// The recording's name (for example `pure-exploration/vector-field/seed-0`).
    pub name: String,
    /// Set (by a `Ctrl-C` handler) to stop at the next batch step.
    pub stop: &'a AtomicBool,
    /// Receives the run's report lines and its progress: the library prints
    /// nothing itself.
    pub report: &'a dyn Report,
    /// Continue the run in the directory from its latest checkpoint, if it has
    /// one (else start it). Refused when the directory's `config.json` differs
    /// from the run's config.
    pub resume: bool,
}

/// Where training stands, reported after every batch step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Environment steps taken so far (a resumed run starts at its checkpoint's).
    pub env_steps: u64,
    /// Environment steps of the whole schedule.
    pub total: u64,
    /// Gradient updates so far.
    pub updates: u64,
    /// Updates per second since learning began in this process (`None` before).
    pub updates_per_s: Option<f64>,
    /// Training has ended (finished or stopped); evaluation follows.
    pub finished: bool,
}

/// What a run tells its caller while it works.
pub trait Report {
    /// A line for the reader: one per training evaluation, one per final
    /// evaluation, and warnings.
    fn line(&self, line: &str);
    /// Training has reached `progress` (ignored unless implemented).
    fn progress(&self, progress: &Progress) {
        let _ = progress;
    }
}

/// Any `Fn(&str)` takes the lines and ignores the progress.
impl<F: Fn(&str)> Report for F {
    fn line(&self, line: &str) {
        self(line);
    }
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
    /// Wall time of the run: the work it keeps, over every process that worked on it.
    pub wall_time: Duration,
}

/// The training curve as CSV: the update and step counts, then every metric of
/// the table ([`metrics::METRICS`]), an undefined value left empty.
pub fn curve_csv(curve: &[EvalPoint]) -> String {
    let mut csv = String::from("updates,env_steps");
    for m in &METRICS {
        let _ = write!(csv, ",{}", m.key);
    }
    csv.push('\n');
    for p in curve {
        let _ = write!(csv, "{},{}", p.updates, p.env_steps);
        for m in &METRICS {
            let _ = write!(csv, ",{}", m.of(&p.summary).map_or(String::new(), |x| x.to_string()));
        }
        csv.push('\n');
    }
    csv
}

/// One line of the scenario's metrics for the terminal.
pub fn describe(s: &Summary, scenario: Scenario) -> String {
    let shown: Vec<String> = scenario.metrics().iter().map(|m| format!("{} {}", m.label, m.format(m.of(s)))).collect();
    shown.join("  ")
}

struct DirObserver<'a> {
    report: &'a dyn Report,
    dir: &'a RunDir,
    recorder: &'a Recorder,
    stop: &'a AtomicBool,
    curve: Vec<EvalPoint>,
    history: RecordHistory,
    /// When this process started training.
    since: Instant,
    /// The run's wall time before this process (from the checkpoint it continues),
    /// and when this process started: a checkpoint records their sum.
    before: Duration,
    start: Instant,
    total: u64,
    total_updates: u64,
    /// When this process did its first update, and the update count then.
    learning_since: Option<(Instant, u64)>,
    scenario: Scenario,
}

impl DirObserver<'_> {
    fn progress(&self, env_steps: u64, updates: u64, finished: bool) -> Progress {
        let updates_per_s =
            self.learning_since.map(|(t0, u0)| (updates - u0) as f64 / t0.elapsed().as_secs_f64().max(1e-9));
        Progress { env_steps, total: self.total, updates, updates_per_s, finished }
    }
}

impl Observer for DirObserver<'_> {
    fn step(&mut self, env_steps: usize, updates: u64) {
        if self.learning_since.is_none() && updates > 0 {
            self.learning_since = Some((Instant::now(), updates));
        }
        self.report.progress(&self.progress(env_steps as u64, updates, false));
    }

    fn stats(&mut self, updates: u64, stats: &UpdateStats) -> Result<(), RunError> {
        self.history.stats.push((updates, *stats));
        self.recorder.training(updates, stats)
    }

    fn eval(&mut self, point: &EvalPoint, states: &[Vec<Vec2>]) -> Result<(), RunError> {
        let density = visit_density(states, VISITATION_CELLS);
        self.recorder.eval_density(point, &density)?;
        self.history.evals.push((*point, density));
        self.curve.push(*point);
        write_atomic(&self.dir.train_metrics(), curve_csv(&self.curve))?;
        let elapsed = self.since.elapsed().as_secs_f64();
        // The updates are the run's cost (the warm-up's steps are nearly free).
        let eta = match self.progress(point.env_steps as u64, point.updates, false).updates_per_s {
            Some(rate) if rate > 0.0 => {
                format!("{:.0} s", self.total_updates.saturating_sub(point.updates) as f64 / rate)
            }
            _ => "-".into(),
        };
        self.report.line(&format!(
            "   updates {:>6}  env steps {:>7}  {}  ({elapsed:.0} s, ETA {eta})",
            point.updates,
            point.env_steps,
            describe(&point.summary, self.scenario),
        ));
        Ok(())
    }

    fn checkpoint(&mut self, snapshot: &Snapshot<'_>) -> Result<(), RunError> {
        checkpoint::save(&self.dir.checkpoint("latest"), snapshot, &self.history, self.before + self.start.elapsed())
    }

    fn stop(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// The leaves of a JSON value by dotted path (`train.env_steps`).
fn leaves(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, String)>) {
    match v {
        serde_json::Value::Object(map) => {
            for (k, x) in map {
                leaves(&if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") }, x, out);
            }
        }
        other => out.push((prefix.to_string(), other.to_string())),
    }
}

/// The fields in which two configs differ, as `field: A there, B here`.
fn config_differences(saved: &serde_json::Value, now: &serde_json::Value) -> Vec<String> {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    leaves("", saved, &mut a);
    leaves("", now, &mut b);
    let a: std::collections::BTreeMap<_, _> = a.into_iter().collect();
    let b: std::collections::BTreeMap<_, _> = b.into_iter().collect();
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let missing = "(not set)".to_string();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| format!("{k}: {} in the run, {} now", a.get(k).unwrap_or(&missing), b.get(k).unwrap_or(&missing)))
        .collect()
}

/// The fields in which the `config.json` text `saved` differs from `now`, or
/// `Err(problem)` when it is not JSON. Compared through `now`'s text, as
/// `config.json` was written, so `f32` fields keep their decimals.
pub(crate) fn saved_config_differences(
    saved: &str,
    now: &impl serde::Serialize,
) -> Result<Result<Vec<String>, String>, RunError> {
    let now: serde_json::Value = serde_json::from_str(&serde_json::to_string(now)?)?;
    Ok(serde_json::from_str::<serde_json::Value>(saved)
        .map(|saved| config_differences(&saved, &now))
        .map_err(|e| format!("its config.json is not JSON ({e})")))
}

/// Checks that the run in `dir` was made with `run`'s (resolved) config, as
/// `--resume` needs of every run it continues or keeps, finished or not: the
/// differing fields are named. A run folder without a readable `config.json`
/// cannot be checked, and is refused.
pub fn same_config(dir: &Path, run: &RunConfig) -> Result<(), RunError> {
    let refuse = |problem: String| RunError::Resume { dir: dir.to_path_buf(), problem };
    let path = RunDir::at(dir).config();
    let text = std::fs::read_to_string(&path)
        .map_err(|e| {
            refuse(format!(
                "its config.json cannot be read ({e}), so the run cannot be checked against this config: restore the file, or pass --force to start the run over"
            ))
        })?;
    let differences = saved_config_differences(&text, run)?.map_err(refuse)?;
    if !differences.is_empty() {
        return Err(refuse(format!(
            "it was made with another config; a resumed run must be the same run. Differences:\n  {}",
            differences.join("\n  ")
        )));
    }
    Ok(())
}

/// A run directory as `--resume` finds it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Finished {
    /// No `summary.json` of a finished run: training or its final evaluation is
    /// still to do.
    No,
    /// A finished run, whole: every file it owns is in place and its final
    /// checkpoint matches its manifest. `--resume` keeps it.
    Whole,
    /// `summary.json` says finished but these files of the run (relative to its
    /// folder) are missing. `--resume` makes the final evaluation and every file
    /// again from the final checkpoint.
    Missing(Vec<String>),
}

/// Whether the run in `dir` is finished and whole. A finished run whose final
/// checkpoint does not match its manifest is an error naming the file: it can
/// be neither kept as whole nor completed.
pub fn finished(dir: &Path) -> Result<Finished, RunError> {
    let dir = RunDir::at(dir);
    if !SummaryFile::read(&dir.summary()).is_ok_and(|s| s.finished().is_some()) {
        return Ok(Finished::No);
    }
    checkpoint::verify(&dir.checkpoint("final"))?;
    let missing: Vec<String> = dir
        .finished_files()
        .iter()
        .filter(|p| !p.is_file())
        .map(|p| p.strip_prefix(dir.root()).unwrap_or(p).display().to_string())
        .collect();
    Ok(if missing.is_empty() { Finished::Whole } else { Finished::Missing(missing) })
}

/// Where a run in `dir` continues from: its final checkpoint when training had
/// ended, else its latest one, else nowhere (a fresh start). A continued run
/// must have been made with `run`'s config; the differing fields are named.
fn find_resume(
    dir: &RunDir,
    run: &RunConfig,
    device: tch::Device,
) -> Result<Option<(crate::train::Resume, RecordHistory, bool)>, RunError> {
    let (final_, latest) = (dir.checkpoint("final"), dir.checkpoint("latest"));
    // A checkpoint folder that exists is continued or refused, never passed over:
    // `load` checks it against its manifest and names what is wrong.
    let (from, finished) = if final_.exists() {
        (final_, true)
    } else if latest.exists() {
        (latest, false)
    } else {
        return Ok(None);
    };
    same_config(dir.root(), run)?;
    let (resume, history) = checkpoint::load(&from, device)?;
    Ok(Some((resume, history, finished)))
}

/// Runs `run` into `dir` (which must not hold another run, unless
/// [`RunOptions::resume`] continues it: the caller decides about `--force`). The
/// configuration is resolved and checked before anything is written;
/// `config.json` holds the resolved value.
pub fn run_to_dir(run: &RunConfig, dir: &Path, opts: &RunOptions<'_>) -> Result<Outcome, RunError> {
    let outcomes = run_batch(vec![BatchRun { experiment: Experiment::new(run)?, dir, opts }])?;
    Ok(outcomes.into_iter().next().expect("one run, one outcome"))
}

/// One run of [`run_batch`]: what [`run_to_dir`] takes.
pub struct BatchRun<'a> {
    /// The run, built ([`Experiment::new`], [`Experiment::with_seed`]).
    pub experiment: Experiment,
    /// Its directory.
    pub dir: &'a Path,
    /// How to run it.
    pub opts: &'a RunOptions<'a>,
}

/// A run's directory, recording and starting point, ready to train.
struct Prepared<'a> {
    experiment: Experiment,
    dir: RunDir,
    scene: Scene,
    recorder: Recorder,
    resume: Option<crate::train::Resume>,
    history: RecordHistory,
    /// Training had ended: only the final evaluations remain.
    finished: bool,
    opts: &'a RunOptions<'a>,
    start: Instant,
    /// The wall time of the work the run continues from (zero for a new run):
    /// the run's wall time is this and this process's.
    before: Duration,
}

/// Runs of one configuration that differ only in their seeds, each into its own
/// directory as [`run_to_dir`] does, trained together
/// ([`crate::train::train_batch`]): every run's files are the files it gets
/// alone. The runs come built, so every configuration was resolved and checked
/// before anything is written. Runs resumed from different points are trained
/// in separate batches, one per point.
pub fn run_batch(runs: Vec<BatchRun<'_>>) -> Result<Vec<Outcome>, RunError> {
    let start = Instant::now();
    // A run's figures, recording and evaluation are the plane's: a world of another
    // dimension is refused before anything is written.
    for r in &runs {
        r.experiment.metrics()?;
    }
    // Trained together, they must fit together.
    let configs: Vec<&RunConfig> = runs.iter().map(|r| r.experiment.config()).collect();
    crate::train::memory::check(&configs)?;
    let mut prepared = Vec::with_capacity(runs.len());
    for r in runs {
        prepared.push(prepare(r.experiment, r.dir, r.opts, start)?);
    }
    // Where each run starts training: a group per starting point.
    let key = |p: &Prepared<'_>| p.resume.as_ref().map(|r| (r.state.step, r.sac.updates()));
    let mut keys: Vec<_> = prepared.iter().filter(|p| !p.finished).map(key).collect();
    keys.sort();
    keys.dedup();
    let mut trained: Vec<Option<Trained>> = (0..prepared.len()).map(|_| None).collect();
    for k in keys {
        let group: Vec<usize> =
            (0..prepared.len()).filter(|&i| !prepared[i].finished && key(&prepared[i]) == k).collect();
        // What each run takes into training, moved out first.
        let mut taken = Vec::new();
        for &i in &group {
            let p = &mut prepared[i];
            taken.push((p.resume.take(), std::mem::take(&mut p.history)));
        }
        let mut observers: Vec<DirObserver<'_>> = Vec::new();
        let mut resumes = Vec::new();
        for (&i, (resume, history)) in group.iter().zip(taken) {
            let p = &prepared[i];
            let (before, start) = (p.before, p.start);
            let run = p.experiment.config();
            let curve = resume.as_ref().map(|r| r.state.curve.clone()).unwrap_or_default();
            if resume.is_some() {
                write_atomic(&p.dir.train_metrics(), curve_csv(&curve))?;
            }
            resumes.push(resume);
            observers.push(DirObserver {
                report: p.opts.report,
                dir: &p.dir,
                recorder: &p.recorder,
                stop: p.opts.stop,
                curve,
                history,
                since: Instant::now(),
                before,
                start,
                total: run.train.env_steps as u64,
                total_updates: total_updates(&run.train),
                learning_since: None,
                scenario: run.scenario(),
            });
        }
        let members = group
            .iter()
            .zip(&mut observers)
            .zip(resumes)
            .map(|((&i, observer), resume)| Member { experiment: &prepared[i].experiment, observer, resume })
            .collect();
        let opts = prepared[group[0]].opts;
        let results = train_batch(members, opts.device, opts.agent_threads)?;
        for ((&i, result), observer) in group.iter().zip(results).zip(&observers) {
            let p = &prepared[i];
            p.opts.report.progress(&observer.progress(result.env_steps as u64, result.sac.updates(), true));
            write_atomic(&p.dir.train_metrics(), curve_csv(&result.curve))?;
            trained[i] = Some(result);
        }
    }
    prepared.into_iter().zip(trained).map(|(p, t)| conclude(p, t)).collect()
}

/// Creates the run's directory, finds where it continues from, writes its
/// config and opens its recording with the history so far.
fn prepare<'a>(
    experiment: Experiment,
    dir: &Path,
    opts: &'a RunOptions<'a>,
    start: Instant,
) -> Result<Prepared<'a>, RunError> {
    let run = experiment.config();
    let dir = RunDir::create(dir)?;
    // What a killed process left under temporary names is incomplete by definition.
    dir.remove_temporaries()?;
    let resume = if opts.resume { find_resume(&dir, run, opts.device)? } else { None };
    write_atomic(&dir.config(), serde_json::to_string_pretty(run)?)?;
    let scene = Scene::new(&experiment, run.record.heat_resolution, run.record.arrows_per_axis)?;
    let recorder = Recorder::create(&opts.name, &dir.recording(), &opts.viewer, &scene)?;
    let (resume, history, finished) = match resume {
        Some((r, history, finished)) => (Some(r), history, finished),
        None => (None, RecordHistory::default(), false),
    };
    recorder.replay(&history)?;
    let before = resume.as_ref().map_or(Duration::ZERO, |r| r.wall_time);
    Ok(Prepared { experiment, dir, scene, recorder, resume, history, finished, opts, start, before })
}

/// After training (`trained`, or `None` for a run whose training had ended
/// before): the final checkpoint, the final evaluations and every file.
fn conclude(p: Prepared<'_>, trained: Option<Trained>) -> Result<Outcome, RunError> {
    let Prepared { experiment, dir, scene, recorder, resume, opts, start, before, .. } = p;
    let (experiment, dir) = (&experiment, &dir);
    let scenario = experiment.config().scenario();
    let trained = match trained {
        None => {
            let r = resume.expect("a finished run resumes from its final checkpoint");
            // Every file is made again from the checkpoint, this one too.
            write_atomic(&dir.train_metrics(), curve_csv(&r.state.curve))?;
            Trained { sac: r.sac, curve: r.state.curve, env_steps: r.state.env_steps, stopped: false, last_eval: None }
        }
        Some(trained) => {
            if trained.stopped {
                let (updates, env_steps) = (trained.sac.updates(), trained.env_steps);
                return interrupted(
                    dir,
                    recorder,
                    opts,
                    before + start.elapsed(),
                    scene,
                    trained.curve,
                    updates,
                    env_steps,
                );
            }
            // The end-of-training checkpoint becomes the final one, in one rename.
            let (latest, final_) = (dir.checkpoint("latest"), dir.checkpoint("final"));
            if final_.exists() {
                std::fs::remove_dir_all(&final_).map_err(|e| RunError::io(&final_, e))?;
            }
            std::fs::rename(&latest, &final_).map_err(|e| RunError::io(&final_, e))?;
            trained
        }
    };
    let mut sac = trained.sac;
    let curve = trained.curve;
    // The periodic evaluation at the last update, if there was one, is the
    // deterministic one on the simulator.
    let mut last_eval = trained.last_eval;
    let mut csv = String::from(
        "policy,dynamics,episode,step,x,y,x_next,y_next,reward_base,reward_shaping,terminated,truncated\n",
    );
    let mut evaluations = Vec::new();
    let mut sampled = Vec::new();
    // Deterministic first: the stochastic evaluations draw from libtorch's generator.
    for policy in [EvalPolicy::Deterministic, EvalPolicy::Stochastic] {
        let p = policy.name();
        for (name, dynamics) in [("simulator", Dynamics::Simulator), ("real", Dynamics::Real)] {
            let evaluation = match (policy, dynamics) {
                (EvalPolicy::Deterministic, Dynamics::Simulator) if last_eval.is_some() => {
                    last_eval.take().expect("checked")
                }
                _ => {
                    let stop = || opts.stop.load(Ordering::SeqCst);
                    match experiment.evaluate_until(&mut sac, dynamics, policy, &stop)? {
                        Some(evaluation) => evaluation,
                        // Training is over and its checkpoint is final: `--resume`
                        // makes the final evaluations again.
                        None => {
                            let (updates, env_steps) = (sac.updates(), trained.env_steps);
                            return interrupted(
                                dir,
                                recorder,
                                opts,
                                before + start.elapsed(),
                                scene,
                                curve,
                                updates,
                                env_steps,
                            );
                        }
                    }
                }
            };
            for (ep, (traj, steps)) in evaluation.states.iter().zip(&evaluation.steps).enumerate() {
                for (k, (w, st)) in traj.windows(2).zip(steps).enumerate() {
                    let (s, sn): (Vec2, Vec2) = (w[0], w[1]);
                    let _ = writeln!(
                        csv,
                        "{p},{name},{ep},{k},{},{},{},{},{},{},{},{}",
                        s.x,
                        s.y,
                        sn.x,
                        sn.y,
                        st.base,
                        st.shaping,
                        u8::from(st.terminated),
                        u8::from(st.truncated)
                    );
                }
            }
            opts.report.line(&format!("   {name}, {}: {}", policy.name(), describe(&evaluation.summary, scenario)));
            match policy {
                EvalPolicy::Deterministic => {
                    recorder.evaluation(sac.updates(), name, &evaluation.states)?;
                    evaluations.push((name, evaluation));
                }
                EvalPolicy::Stochastic => sampled.push(evaluation.summary),
            }
        }
    }
    write_atomic(&dir.trajectories(), csv)?;

    let maps: Vec<(&str, &[Vec<Vec2>])> = evaluations.iter().map(|(name, e)| (*name, e.states.as_slice())).collect();
    figures::visitation(&dir.figure("visitation.png"), &scene, &maps)?;
    let label = opts.name.as_str();
    let panel = Panel { label, scene: &scene, states: &evaluations[0].1.states, curve: &curve };
    figures::training_curves(&dir.figure("training.png"), &[panel])?;

    // Evaluated in the order simulator, real (the `for` above).
    let summary = RunSummary {
        alpha: Some(sac.alpha(0)),
        env_steps: trained.env_steps as u64,
        simulator: evaluations[0].1.summary,
        real: evaluations[1].1.summary,
        stochastic: OnBothDynamics { simulator: sampled[0], real: sampled[1] },
        updates: sac.updates(),
        wall_time_s: (before + start.elapsed()).as_secs_f64(),
    };
    // The recording is in place before `summary.json`, the last word: a run with a
    // summary is complete, and one killed before it is finished by `--resume`.
    finish(recorder, opts.report)?;
    write_atomic(&dir.summary(), SummaryFile::Finished(Box::new(summary)).to_json())?;
    Ok(Outcome { scene, curve, evaluations, stopped: false, wall_time: before + start.elapsed() })
}

/// A run stopped before its end: `summary.json` says so (with how far it got),
/// the recording is finished, and `--resume` continues from the checkpoint.
#[allow(clippy::too_many_arguments)]
fn interrupted(
    dir: &RunDir,
    recorder: Recorder,
    opts: &RunOptions<'_>,
    wall_time: Duration,
    scene: Scene,
    curve: Vec<EvalPoint>,
    updates: u64,
    env_steps: usize,
) -> Result<Outcome, RunError> {
    let note = SummaryFile::Interrupted(metrics::Interrupted {
        interrupted: true,
        updates,
        env_steps: env_steps as u64,
        wall_time_s: wall_time.as_secs_f64(),
    });
    write_atomic(&dir.summary(), note.to_json())?;
    finish(recorder, opts.report)?;
    Ok(Outcome { scene, curve, evaluations: Vec::new(), stopped: true, wall_time })
}

/// Finishes the recording, showing a viewer's warning if there is one.
fn finish(recorder: Recorder, report: &dyn Report) -> Result<(), RunError> {
    if let Some(warning) = recorder.finish()? {
        report.line(&format!("warning: {warning}; the .rrd file has all of it"));
    }
    Ok(())
}
