//! `frontier-reproduce <scenario>`: trains every design of a scenario (one per
//! config file of the profile's scenario folder),
//! evaluates the frozen policies on the simulator and the "real" dynamics, and
//! writes one run directory per design and seed plus a comparison figure per seed.
//! `cargo xtask reproduce` runs it with libtorch set up.

use std::cell::Cell;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::Parser;
use experiments::cli::{Common, designs, partial_dir, replace_run};
use experiments::config::SCENARIO_FILE;
use experiments::output::figures::{self, Panel};
use experiments::output::record::{self, Viewer};
use experiments::output::rundir::RunDir;
use experiments::run::{self, BatchRun, Finished, Outcome, Progress, Report, RunOptions, run_batch};
use experiments::train::{Experiment, RunConfig};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

#[derive(Parser)]
#[command(
    about = "Reproduce a scenario of the paper: train every design of the profile, evaluate, write results, figures and a Rerun recording"
)]
struct Args {
    /// `pure-exploration` or `goal-directed` (any folder of the profile).
    scenario: String,
    #[command(flatten)]
    common: Common,
    /// Train each run on its own, one after another, instead of a design's seeds as
    /// one batch (one learner holding every seed's agent, one box-world batch
    /// holding every seed's environments): the same files, since each seed of a
    /// batch computes what it computes alone (with one learner thread, about the
    /// same wall time; `docs/performance.md`).
    #[arg(long)]
    separate_seeds: bool,
    /// Start a Rerun viewer and stream the recordings to it (needs `rerun` on PATH).
    #[arg(long, conflicts_with = "connect")]
    spawn: bool,
    /// Stream the recordings to a running Rerun viewer (default URL if none given).
    #[arg(long, num_args = 0..=1, default_missing_value = record::DEFAULT_VIEWER_URL, value_name = "URL")]
    connect: Option<String>,
    /// The threads a batch's seeds are spread over, each thread training its share
    /// of the seeds as one batch (default: one per core). Unlike
    /// `--learner-threads` this changes no number: with one learner thread (the
    /// default) every seed computes exactly what it computes alone. It has no
    /// effect on a lone seed or on a GPU.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    agent_threads: Option<u64>,
}

/// A run's report on the terminal: a progress bar (hidden when stderr is not a
/// terminal) with the lines printed above it.
struct Terminal {
    bar: ProgressBar,
    /// The bar has been placed at the run's first position (a resumed run's).
    placed: Cell<bool>,
    /// Put before each line: which seed of a batch it is about (empty alone).
    label: String,
}

impl Terminal {
    /// A bar among `bars` (one per run of a batch), and the label of its lines.
    fn new(bars: &MultiProgress, name: &str, label: String) -> Self {
        let bar = bars.add(ProgressBar::new(0));
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{elapsed_precise}] {wide_bar:.cyan/blue} {human_pos}/{human_len} env steps ({per_sec}, ETA {eta}) {msg}",
            )
            .expect("the progress template is valid"),
        );
        bar.set_prefix(name.to_string());
        Self { bar, placed: Cell::new(false), label }
    }
}

impl Report for Terminal {
    fn line(&self, line: &str) {
        if self.label.is_empty() {
            self.bar.suspend(|| eprintln!("{line}"));
        } else {
            let rest = line.trim_start();
            let indent = &line[..line.len() - rest.len()];
            self.bar.suspend(|| eprintln!("{indent}{} {rest}", self.label));
        }
    }

    fn progress(&self, p: &Progress) {
        if p.finished {
            self.bar.finish_and_clear();
            return;
        }
        self.bar.set_position(p.env_steps);
        if !self.placed.replace(true) {
            // A resumed run starts part-way: its rate counts from here.
            self.bar.set_length(p.total);
            self.bar.reset_eta();
        }
        if let Some(rate) = p.updates_per_s {
            self.bar.set_message(format!("{} updates, {rate:.0}/s", p.updates));
        }
    }
}

/// Where the run of `design` and `seed` goes.
fn run_dir(args: &Args, design: &str, seed: u64) -> PathBuf {
    args.common.out.join(&args.scenario).join(design).join(format!("seed-{seed}"))
}

/// Writes the comparison figure of `seed` from its designs' outcomes.
fn comparison<'a>(args: &Args, seed: u64, outcomes: impl Iterator<Item = (&'a str, &'a Outcome)>) -> Result<()> {
    let panels: Vec<Panel<'_>> = outcomes
        .map(|(design, o)| Panel {
            label: design,
            scene: &o.scene,
            states: &o.evaluations[0].1.states,
            curve: &o.curve,
        })
        .collect();
    let figures_dir = args.common.out.join(&args.scenario).join("figures");
    std::fs::create_dir_all(&figures_dir).with_context(|| format!("cannot create {}", figures_dir.display()))?;
    let path = figures_dir.join(format!("comparison-seed-{seed}.png"));
    figures::comparison(&path, &format!("{}, seed {seed}: evaluation on the simulator", args.scenario), &panels)
        .map_err(|e| anyhow!(e))?;
    eprintln!("== comparison figure: {}", path.display());
    Ok(())
}

fn main() -> Result<()> {
    // Flush-to-zero before any thread starts (rayon's pool, libtorch's), so that
    // every thread doing arithmetic inherits one floating-point mode and no
    // number depends on which computation happened to run first.
    sac_flow::flush_denormals();
    let args = Args::parse();
    let (seeds, device) = args.common.check("scenario", &args.scenario)?;
    let agent_threads = match args.agent_threads {
        Some(n) => n as usize,
        None => std::thread::available_parallelism().map_or(1, usize::from),
    };
    let dir = args.common.configs.join(&args.common.profile).join(&args.scenario);
    if !dir.is_dir() {
        bail!(
            "no configs for scenario `{}` in profile `{}`: {} does not exist",
            args.scenario,
            args.common.profile,
            dir.display()
        );
    }
    let designs = designs(&dir, SCENARIO_FILE, args.common.design.as_deref())?;
    let designs: Vec<&str> = designs.iter().map(String::as_str).collect();
    // Every config is read, resolved and checked (level set included) for every
    // seed, and every target folder is checked, before any folder is touched.
    let mut configs = Vec::new();
    for design in &designs {
        let path = dir.join(format!("{design}.json"));
        let run = RunConfig::from_profile(&dir, design).map_err(|e| anyhow!(e))?;
        for (field, value) in [("train.seed", run.train.seed), ("learner.seed", run.learner.seed)] {
            if value != 0 {
                bail!(
                    "{}: {field} is {value}, but a run's seed comes from --first-seed and --seeds: remove the field (or pass --first-seed {value})",
                    path.display()
                );
            }
        }
        // Nothing built depends on the seed: one build serves every seed.
        let experiment =
            Experiment::new(&run).map_err(|e| anyhow!(e)).with_context(|| format!("{}", path.display()))?;
        configs.push((*design, experiment));
    }
    let mut plan = Vec::new();
    for &seed in &seeds {
        for (design, base) in &configs {
            let run = base.with_seed(seed);
            let d = run_dir(&args, design, seed);
            if d.exists() && !args.common.force && !args.common.resume {
                bail!(
                    "{} exists: pass --resume to continue it from its latest checkpoint, or --force to replace it",
                    d.display()
                );
            }
            // Every run `--resume` continues or keeps, finished or not, must be the
            // run this config makes: checked for all of them before any work. (A
            // folder killed before its config was written holds nothing to keep,
            // and starts again.)
            if args.common.resume {
                let partial = partial_dir(&d);
                for made in [&d, &partial] {
                    let finished = run::finished(made).map_err(|e| anyhow!(e))?;
                    if made.join("config.json").exists() || finished != Finished::No {
                        run::same_config(made, run.config()).map_err(|e| anyhow!(e))?;
                    }
                }
            }
            plan.push((seed, *design, run, d));
        }
    }
    // Each batch must fit in memory: checked for all of them before any work.
    for design in &designs {
        let mut runs: Vec<&RunConfig> = plan.iter().filter(|p| p.1 == *design).map(|p| p.2.config()).collect();
        if args.separate_seeds {
            runs.truncate(1);
        }
        experiments::train::memory::check(&runs)
            .map_err(|e| anyhow!(experiments::error::RunError::Config(e)))
            .with_context(|| format!("{}/{design}", args.scenario))?;
    }
    let viewer = match (&args.connect, args.spawn) {
        (Some(url), _) => Viewer::Connect(url.clone()),
        (None, true) => Viewer::Spawn,
        (None, false) => Viewer::None,
    };
    match &viewer {
        Viewer::Spawn => record::spawn_viewer().map_err(|e| anyhow!(e))?,
        Viewer::Connect(url) => record::check_viewer(url).map_err(|e| anyhow!(e))?,
        Viewer::None => {}
    }
    static STOP: AtomicBool = AtomicBool::new(false);
    ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            eprintln!("\nsecond Ctrl-C: exiting now; the last checkpoint stays, and --resume continues from it");
            // `_exit`, not `exit`: the main thread may be inside libtorch, and the
            // process's exit handlers (libtorch's static destructors among them)
            // must not run under it.
            // SAFETY: `_exit` ends the process at once; nothing runs after it.
            unsafe { libc::_exit(130) }
        }
        eprintln!("\nCtrl-C (or SIGTERM): stopping after this step, keeping the checkpoint and the metrics so far (Ctrl-C again to exit at once)");
    })
    .context("cannot install the Ctrl-C handler")?;

    let start = Instant::now();
    // The batches: every seed of a design trained together (one learner, one
    // box-world batch), or each run alone with --separate-seeds.
    let batches: Vec<Vec<usize>> = if args.separate_seeds {
        (0..plan.len()).map(|i| vec![i]).collect()
    } else {
        designs.iter().map(|d| (0..plan.len()).filter(|&i| plan[i].1 == *d).collect()).collect()
    };
    let bars = MultiProgress::new();
    let mut outcomes: Vec<Option<Outcome>> = (0..plan.len()).map(|_| None).collect();
    for batch in batches {
        // Where each run of the batch goes, and which are already done.
        let mut members = Vec::new();
        for &i in &batch {
            let (seed, design, _, d) = &plan[i];
            let name = format!("{}/{design}/seed-{seed}", args.scenario);
            if STOP.load(Ordering::SeqCst) {
                eprintln!("stopped before {name}: nothing of it was started or removed");
                std::process::exit(130);
            }
            let partial = partial_dir(d);
            let target = if args.common.resume {
                // The replacement a `--force` was training, else the run itself.
                if partial.exists() {
                    partial.clone()
                } else {
                    match run::finished(d).map_err(|e| anyhow!(e))? {
                        Finished::Whole => {
                            // What a killed process left under temporary names goes.
                            RunDir::at(d).remove_temporaries().map_err(|e| anyhow!(e))?;
                            eprintln!("== {name}: finished in {}, kept", d.display());
                            continue;
                        }
                        Finished::Missing(files) => {
                            eprintln!(
                                "== {name}: finished, but {} missing: made again from checkpoints/final",
                                files.join(", ")
                            );
                            d.clone()
                        }
                        Finished::No => d.clone(),
                    }
                }
            } else {
                // An existing run (`--force`) stays until its replacement is complete.
                let target = if d.exists() { partial.clone() } else { d.clone() };
                if target.exists() {
                    std::fs::remove_dir_all(&target)
                        .with_context(|| format!("cannot remove the unfinished {}", target.display()))?;
                }
                target
            };
            eprintln!("== {name} → {}", d.display());
            members.push((i, name, target));
        }
        if members.is_empty() {
            continue;
        }
        if members.len() > 1 {
            let threads = sac_flow::Team::thread_count(members.len(), agent_threads, device);
            let plural = if threads == 1 { "" } else { "s" };
            eprintln!("   ({} seeds trained as one batch, on {threads} thread{plural})", members.len());
        }
        // In a batch, each line says whose it is.
        let label = |i: usize| if members.len() > 1 { format!("seed {}:", plan[i].0) } else { String::new() };
        let terminals: Vec<Terminal> =
            members.iter().map(|(i, name, _)| Terminal::new(&bars, name, label(*i))).collect();
        let opts: Vec<RunOptions<'_>> = members
            .iter()
            .zip(&terminals)
            .map(|((_, name, _), terminal)| RunOptions {
                device,
                agent_threads,
                viewer: viewer.clone(),
                name: name.clone(),
                stop: &STOP,
                report: terminal,
                resume: args.common.resume,
            })
            .collect();
        let runs: Vec<BatchRun<'_>> = members
            .iter()
            .zip(&opts)
            .map(|((i, _, target), opts)| BatchRun { experiment: plan[*i].2.clone(), dir: target, opts })
            .collect();
        let results = run_batch(runs).map_err(|e| anyhow!(e)).with_context(|| {
            let dirs: Vec<String> = members.iter().map(|(_, _, t)| t.display().to_string()).collect();
            format!("run {}", dirs.join(", "))
        })?;
        let mut interrupted = false;
        for ((i, _, target), outcome) in members.iter().zip(results) {
            let d = &plan[*i].3;
            if outcome.stopped {
                eprintln!(
                    "interrupted: {} holds its checkpoint, train_metrics.csv and recording.rrd so far; \
                     the same command with --resume continues it",
                    target.display()
                );
                if target != d {
                    eprintln!("   the run it was to replace is still in {}", d.display());
                }
                interrupted = true;
                continue;
            }
            if target != d {
                replace_run(target, d)?;
            }
            eprintln!("   {}: done in {:.0} s", d.display(), outcome.wall_time.as_secs_f64());
            outcomes[*i] = Some(outcome);
        }
        if interrupted {
            std::process::exit(130);
        }
        // A seed's comparison figure as soon as all its designs ran in this command.
        for &seed in &seeds {
            let of_seed: Vec<usize> = (0..plan.len()).filter(|&i| plan[i].0 == seed).collect();
            let done = of_seed.iter().all(|&i| outcomes[i].is_some());
            let now = batch.iter().any(|i| of_seed.contains(i));
            if designs.len() > 1 && done && now {
                comparison(&args, seed, of_seed.iter().map(|&i| (plan[i].1, outcomes[i].as_ref().expect("done"))))?;
            }
        }
    }
    eprintln!(
        "== all runs done in {:.0} s; results in {}",
        start.elapsed().as_secs_f64(),
        args.common.out.join(&args.scenario).display()
    );
    Ok(())
}
