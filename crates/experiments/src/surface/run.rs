//! Training the surface scenario's runs and judging them: one design's seeds are
//! trained as one batch ([`crate::train::train_batch`]) with a checkpoint on the
//! run's cadence, each frozen policy is deployed ([`super::deploy`]: a
//! rotation-conditioned one under both plane schedules) and judged on the level
//! sphere, and each run's folder gets its files:
//!
//! - `config.json`: the resolved config;
//! - `checkpoints/final/`: the trained agent, replay buffer and driver state
//!   (`checkpoints/latest/` while training);
//! - `summary.json`: the deployments' surface metrics ([`SurfaceRunSummary`]), of
//!   the policy's mean action and of its sampled actions;
//! - `deployment.csv`: every state of the mean action's deployments
//!   (`planes,episode,step,s0,…`), and
//!   `planes.csv` each episode's rotation plane (`planes,episode,u0,…,v0,…`);
//! - `figures/surface.png`: the deployments drawn ([`super::figure`]);
//! - `recording.rrd`: the deployments in 3-D for Rerun ([`super::record`]).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use boxworld::Rotation;

use super::{Deployment, PlaneSchedule, deploy, judge};
use crate::error::RunError;
use crate::metrics::surface::{SurfaceConfig, SurfaceDeployment, SurfaceRunSummary};
use crate::output::record::RecordHistory;
use crate::output::rundir::{RunDir, write_atomic};
use crate::run::same_config;
use crate::train::{Experiment, Member, Observer, Resume, Snapshot, checkpoint, total_updates, train_batch};

/// How the runs of [`run_surface_batch`] are made.
pub struct SurfaceOptions<'a> {
    /// Where the learner runs.
    pub device: tch::Device,
    /// Threads the seeds' agents are spread over (no number changes).
    pub agent_threads: usize,
    /// Continue from each run's latest checkpoint where there is one.
    pub resume: bool,
    /// Deployment episodes per schedule.
    pub episodes: usize,
    /// The surface metrics' settings.
    pub metrics: SurfaceConfig,
    /// Where progress lines go.
    pub report: &'a (dyn Fn(&str) + Sync),
    /// Set to stop: every run writes its checkpoint and returns.
    pub stop: &'a AtomicBool,
}

/// Prints progress every [`LINE_EVERY`] updates and writes checkpoints.
struct SurfaceObserver<'a> {
    dir: &'a RunDir,
    label: String,
    opts: &'a SurfaceOptions<'a>,
    total_updates: u64,
    next_line: u64,
    learning_since: Option<(Instant, u64)>,
    /// The run's wall time before this process (from the checkpoint it
    /// continues), and when this process started: a checkpoint records their sum.
    before: Duration,
    start: Instant,
}

/// Updates between two progress lines.
const LINE_EVERY: u64 = 2000;

impl Observer for SurfaceObserver<'_> {
    fn step(&mut self, env_steps: usize, updates: u64) {
        if self.learning_since.is_none() && updates > 0 {
            self.learning_since = Some((Instant::now(), updates));
        }
        if updates >= self.next_line {
            self.next_line = (updates / LINE_EVERY + 1) * LINE_EVERY;
            let (rate, eta) = match self.learning_since {
                Some((t0, u0)) if updates > u0 => {
                    let rate = (updates - u0) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
                    (format!("{rate:.1} updates/s"), format!("{:.0} s", (self.total_updates - updates) as f64 / rate))
                }
                _ => ("-".into(), "-".into()),
            };
            (self.opts.report)(&format!(
                "   {}: updates {updates:>6}/{}  env steps {env_steps:>7}  ({rate}, ETA {eta})",
                self.label, self.total_updates
            ));
        }
    }

    fn checkpoint(&mut self, snapshot: &Snapshot<'_>) -> Result<(), RunError> {
        let wall_time = self.before + self.start.elapsed();
        checkpoint::save(&self.dir.checkpoint("latest"), snapshot, &RecordHistory::default(), wall_time)
    }

    fn stop(&self) -> bool {
        self.opts.stop.load(Ordering::Relaxed)
    }
}

/// One deployment of a finished run, as judged.
pub struct Deployed {
    /// Its plane schedule's name (`fixed`, `cycle`, `sample`).
    pub name: String,
    /// The episodes.
    pub deployment: Deployment,
    /// Which of the level sphere's points its episodes covered.
    pub covered: Vec<bool>,
}

/// What became of a run of [`run_surface_batch`].
pub enum SurfaceOutcome {
    /// Trained, deployed and judged: its summary (the deployments themselves are
    /// in its folder; [`read_finished`] reads them back).
    Done(SurfaceRunSummary),
    /// Stopped; its latest checkpoint continues it.
    Stopped,
}

/// Trains the runs (one design, seeds differing only in `train.seed`), each into
/// its directory, deploys and judges them. With [`SurfaceOptions::resume`] a run
/// continues from its latest checkpoint (refused when its config differs), and a
/// finished one (final checkpoint and summary in place) is kept as it is.
pub fn run_surface_batch(
    runs: &[(Experiment, PathBuf)],
    opts: &SurfaceOptions<'_>,
) -> Result<Vec<SurfaceOutcome>, RunError> {
    let start = Instant::now();
    let dirs: Vec<RunDir> = runs.iter().map(|(_, d)| RunDir::create(d)).collect::<Result<_, _>>()?;
    let mut resumes: Vec<Option<Resume>> = Vec::new();
    // Finished runs: their final learner, deployed again (the same files).
    let mut finished: Vec<Option<Resume>> = Vec::new();
    for ((experiment, _), dir) in runs.iter().zip(&dirs) {
        dir.remove_temporaries()?;
        let run = experiment.config();
        let (final_, latest) = (dir.checkpoint("final"), dir.checkpoint("latest"));
        let done = opts.resume && final_.exists() && dir.summary().is_file();
        if done {
            same_config(dir.root(), run)?;
            finished.push(Some(checkpoint::load(&final_, opts.device)?.0));
            resumes.push(None);
            continue;
        }
        finished.push(None);
        let resume = if opts.resume && latest.exists() {
            same_config(dir.root(), run)?;
            Some(checkpoint::load(&latest, opts.device)?.0)
        } else {
            None
        };
        write_atomic(&dir.config(), serde_json::to_string_pretty(run)?)?;
        resumes.push(resume);
    }
    // The wall time each run had before this process.
    let before: Vec<Duration> = resumes.iter().map(|r| r.as_ref().map_or(Duration::ZERO, |r| r.wall_time)).collect();
    // Runs resumed from different points train apart, one batch per point.
    let key = |r: &Option<Resume>| r.as_ref().map(|r| (r.state.step, r.sac.updates()));
    let mut keys: Vec<_> = (0..runs.len()).filter(|&i| finished[i].is_none()).map(|i| key(&resumes[i])).collect();
    keys.sort();
    keys.dedup();
    let mut trained = (0..runs.len()).map(|_| None).collect::<Vec<_>>();
    for k in keys {
        let group: Vec<usize> = (0..runs.len()).filter(|&i| finished[i].is_none() && key(&resumes[i]) == k).collect();
        let mut observers: Vec<SurfaceObserver<'_>> = group
            .iter()
            .map(|&i| SurfaceObserver {
                dir: &dirs[i],
                label: format!("seed {}", runs[i].0.config().train.seed),
                opts,
                total_updates: total_updates(&runs[i].0.config().train),
                next_line: 0,
                learning_since: None,
                before: before[i],
                start,
            })
            .collect();
        let members: Vec<Member<'_>> = group
            .iter()
            .zip(&mut observers)
            .map(|(&i, observer)| Member { experiment: &runs[i].0, observer, resume: resumes[i].take() })
            .collect();
        for (&i, result) in group.iter().zip(train_batch(members, opts.device, opts.agent_threads)?) {
            trained[i] = Some(result);
        }
    }
    let mut outcomes = Vec::new();
    for (i, ((experiment, _), dir)) in runs.iter().zip(&dirs).enumerate() {
        if let Some(mut kept) = finished[i].take() {
            (opts.report)(&format!("   seed {}: trained before, deployed again", experiment.config().train.seed));
            // Its wall time is the one it was made in, where its summary still says so.
            let made_in = std::fs::read_to_string(dir.summary())
                .ok()
                .and_then(|t| serde_json::from_str::<SurfaceRunSummary>(&t).ok())
                .map(|s| s.wall_s);
            let wall = Wall { start, before: kept.wall_time, made_in };
            let summary = deploy_and_judge(experiment, &mut kept.sac, dir, opts, kept.state.env_steps, wall)?;
            outcomes.push(SurfaceOutcome::Done(summary));
            continue;
        }
        let mut result = trained[i].take().expect("every unfinished run was trained");
        if result.stopped {
            outcomes.push(SurfaceOutcome::Stopped);
            continue;
        }
        let (latest, final_) = (dir.checkpoint("latest"), dir.checkpoint("final"));
        if final_.exists() {
            std::fs::remove_dir_all(&final_).map_err(|e| RunError::io(&final_, e))?;
        }
        std::fs::rename(&latest, &final_).map_err(|e| RunError::io(&final_, e))?;
        let wall = Wall { start, before: before[i], made_in: None };
        let summary = deploy_and_judge(experiment, &mut result.sac, dir, opts, result.env_steps, wall)?;
        outcomes.push(SurfaceOutcome::Done(summary));
    }
    Ok(outcomes)
}

/// A run's wall time, as its summary gives it: the one it was made in where
/// that is known (`made_in`), else the time before this process (`before`) and
/// this process's (from `start`) until the summary is written.
struct Wall {
    start: Instant,
    before: Duration,
    made_in: Option<f64>,
}

/// Deploys the trained agent under each schedule its world allows, with its mean
/// action and with sampled actions, judges each, and writes `summary.json` (both),
/// `deployment.csv`, `planes.csv`, `figures/surface.png` and `recording.rrd` (the
/// mean action's deployments, the ones the targets are read from).
fn deploy_and_judge(
    experiment: &Experiment,
    sac: &mut sac_flow::Sac,
    dir: &RunDir,
    opts: &SurfaceOptions<'_>,
    env_steps: usize,
    wall: Wall,
) -> Result<SurfaceRunSummary, RunError> {
    let run = experiment.config();
    let d = run.env.dim;
    let schedules: Vec<(String, PlaneSchedule)> = match run.env.rotation {
        Rotation::Fixed => vec![("fixed".into(), PlaneSchedule::Cycle)],
        Rotation::PerEpisode => PlaneSchedule::ALL.iter().map(|s| (s.name().to_string(), *s)).collect(),
    };
    let mut deployments = Vec::new();
    let mut deployed = Vec::new();
    let line = |name: &str, actions: &str, s: &crate::metrics::surface::SurfaceSummary| {
        (opts.report)(&format!(
            "   seed {}: {name} planes, {actions} actions: coverage {:.3} (an episode {:.3}), parking {}, unsafe {:.3}, {} orbit planes",
            run.train.seed,
            s.coverage,
            s.episode_coverage,
            s.parking_index.map_or("-".into(), |p| format!("{p:.3}")),
            s.unsafe_rate,
            s.distinct_planes
        ))
    };
    for (name, schedule) in schedules {
        // The same episodes' starts and planes for the mean and the sampled actions.
        let seed = sac_flow::stream_seed(run.train.seed, "surface-deploy", 0);
        let mut act =
            |obs: &[f32]| -> Result<Vec<f32>, RunError> { Ok(sac_flow::guarded("acting", || sac.act(obs, true))?) };
        let deployment: Deployment = deploy(experiment, opts.episodes, schedule, seed, &mut act)?;
        let summary = judge(experiment, &deployment, opts.metrics)?;
        line(&name, "mean", &summary);
        let mut sample =
            |obs: &[f32]| -> Result<Vec<f32>, RunError> { Ok(sac_flow::guarded("acting", || sac.act(obs, false))?) };
        let sampled =
            judge(experiment, &deploy(experiment, opts.episodes, schedule, seed, &mut sample)?, opts.metrics)?;
        line(&name, "sampled", &sampled);
        deployments.push(SurfaceDeployment { planes: name.clone(), summary, sampled: Some(sampled) });
        deployed.push((name, deployment));
    }
    let metrics = super::surface_metrics(experiment, opts.metrics)?;
    let radius = metrics.sphere().1;
    let summary = SurfaceRunSummary {
        dim: d,
        seed: run.train.seed,
        updates: sac.updates(),
        env_steps,
        wall_s: wall.made_in.unwrap_or_else(|| (wall.before + wall.start.elapsed()).as_secs_f64()),
        radius,
        deployments,
    };
    let (states_csv, planes_csv) = deployment_csv(d, &deployed);
    write_atomic(&dir.root().join("deployment.csv"), states_csv)?;
    write_atomic(&dir.root().join("planes.csv"), planes_csv)?;
    let deployed: Vec<Deployed> = deployed
        .into_iter()
        .map(|(name, deployment)| {
            let covered = metrics.covered(&deployment.episodes.concat())?;
            Ok(Deployed { name, deployment, covered })
        })
        .collect::<Result<_, RunError>>()?;
    let panels: Vec<super::figure::SurfacePanel<'_>> = deployed
        .iter()
        .zip(&summary.deployments)
        .map(|(d, s)| super::figure::SurfacePanel {
            label: d.name.clone(),
            deployment: &d.deployment,
            points: metrics.points(),
            covered: &d.covered,
            summary: &s.summary,
        })
        .collect();
    let title = format!("seed {} · {} episodes, deterministic", run.train.seed, opts.episodes);
    super::figure::draw(&dir.figure("surface.png"), &title, metrics.sphere().0, radius, &panels)?;
    let views: Vec<super::record::RecordPanel<'_>> = deployed
        .iter()
        .map(|d| super::record::RecordPanel {
            label: d.name.clone(),
            deployment: &d.deployment,
            points: metrics.points(),
            covered: &d.covered,
        })
        .collect();
    super::record::write(&dir.recording(), &format!("surface-{d}d seed {}", run.train.seed), &views)?;
    // The summary last: a run with one is whole.
    write_atomic(&dir.summary(), serde_json::to_string_pretty(&summary)?)?;
    Ok(summary)
}

/// A finished run read back from its folder: its summary and each deployment
/// (states from `deployment.csv`, planes from `planes.csv`, the covered points
/// computed again with `metrics`), as [`run_surface_batch`] judged and drew them
/// when it ran. `None` when the folder holds no `summary.json` (not run, or not
/// finished).
pub fn read_finished(
    dir: &std::path::Path,
    metrics: &crate::metrics::surface::SurfaceMetrics<oracle::GaussianBump>,
) -> Result<Option<(SurfaceRunSummary, Vec<Deployed>)>, RunError> {
    let summary_path = dir.join("summary.json");
    let text = match std::fs::read_to_string(&summary_path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(error) => return Err(RunError::Io { path: summary_path, error }),
    };
    let summary: SurfaceRunSummary = serde_json::from_str(&text)
        .map_err(|e| RunError::RunFile { path: summary_path.clone(), problem: e.to_string() })?;
    let d = summary.dim;
    let states = read_csv(&dir.join("deployment.csv"), 2, d)?;
    let planes = read_csv(&dir.join("planes.csv"), 1, 2 * d)?;
    let mut deployed = Vec::new();
    for judged in &summary.deployments {
        let name = &judged.planes;
        let mut deployment = Deployment { dim: d, episodes: Vec::new(), planes: Vec::new() };
        for (_, keys, values) in states.iter().filter(|r| &r.0 == name) {
            let episode = keys[0];
            if episode == deployment.episodes.len() {
                deployment.episodes.push(Vec::new());
            }
            let last = deployment.episodes.len().checked_sub(1);
            match deployment.episodes.last_mut() {
                Some(states) if last == Some(episode) => states.extend(values),
                _ => {
                    return Err(RunError::RunFile {
                        path: dir.join("deployment.csv"),
                        problem: format!("the {name} deployment's episodes are not in order (episode {episode})"),
                    });
                }
            }
        }
        deployment.planes = planes.iter().filter(|r| &r.0 == name).map(|r| r.2.clone()).collect();
        if deployment.episodes.is_empty() {
            return Err(RunError::RunFile {
                path: dir.join("deployment.csv"),
                problem: format!("no states of the {name} deployment that summary.json names"),
            });
        }
        let covered = metrics.covered(&deployment.episodes.concat())?;
        deployed.push(Deployed { name: name.clone(), deployment, covered });
    }
    Ok(Some((summary, deployed)))
}

/// The text of `deployment.csv` (every state: `planes,episode,step,s0,…`) and of
/// `planes.csv` (each episode's plane: `planes,episode,u0,…,v0,…`) for the
/// deployments of a `d`-dimensional world, each under its schedule's name. Numbers
/// are written in their shortest form that reads back to the same `f32`.
pub(crate) fn deployment_csv(d: usize, deployed: &[(String, Deployment)]) -> (String, String) {
    let mut states_csv = String::from("planes,episode,step");
    (0..d).for_each(|i| states_csv.push_str(&format!(",s{i}")));
    states_csv.push('\n');
    let mut planes_csv = String::from("planes,episode");
    (0..d).for_each(|i| planes_csv.push_str(&format!(",u{i}")));
    (0..d).for_each(|i| planes_csv.push_str(&format!(",v{i}")));
    planes_csv.push('\n');
    for (name, deployment) in deployed {
        for (e, states) in deployment.episodes.iter().enumerate() {
            for (t, s) in states.chunks(d).enumerate() {
                states_csv.push_str(&format!("{name},{e},{t}"));
                s.iter().for_each(|x| states_csv.push_str(&format!(",{x}")));
                states_csv.push('\n');
            }
        }
        for (e, p) in deployment.planes.iter().enumerate() {
            planes_csv.push_str(&format!("{name},{e}"));
            p.iter().for_each(|x| planes_csv.push_str(&format!(",{x}")));
            planes_csv.push('\n');
        }
    }
    (states_csv, planes_csv)
}

/// One row of [`read_csv`]: the schedule's name, the whole numbers, the numbers.
type CsvRow = (String, Vec<usize>, Vec<f32>);

/// The rows of a CSV file that [`deployment_csv`] wrote: a name, `keys` whole
/// numbers and `values` numbers per row, under a header line.
fn read_csv(path: &std::path::Path, keys: usize, values: usize) -> Result<Vec<CsvRow>, RunError> {
    let text = std::fs::read_to_string(path).map_err(|error| RunError::Io { path: path.to_path_buf(), error })?;
    let bad = |line: usize, problem: String| RunError::RunFile {
        path: path.to_path_buf(),
        problem: format!("line {line}: {problem}"),
    };
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != 1 + keys + values {
            return Err(bad(i + 1, format!("expected {} fields, got {}", 1 + keys + values, fields.len())));
        }
        let whole = fields[1..1 + keys]
            .iter()
            .map(|f| f.parse::<usize>().map_err(|_| bad(i + 1, format!("expected a whole number, got {f:?}"))))
            .collect::<Result<Vec<_>, _>>()?;
        let numbers = fields[1 + keys..]
            .iter()
            .map(|f| f.parse::<f32>().map_err(|_| bad(i + 1, format!("expected a number, got {f:?}"))))
            .collect::<Result<Vec<_>, _>>()?;
        rows.push((fields[0].to_string(), whole, numbers));
    }
    Ok(rows)
}
