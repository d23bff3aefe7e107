//! `frontier-surface`: the scenario beyond the plane. Trains every design of
//! `configs/<profile>/surface-<d>d/` (one fixed rotation plane, the same with a
//! higher entropy target, a policy conditioned on a rotation plane drawn per
//! episode, the state-intrinsic and SMM baselines), deploys each frozen policy and judges
//! it on the level sphere (`experiments::surface`), one run folder per design and
//! seed, and prints the table. `cargo xtask reproduce surface` runs it with libtorch
//! set up.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, anyhow, bail};
use clap::Parser;
use experiments::cli::{Common, designs, partial_dir, replace_run};
use experiments::config::SCENARIO_FILE;
use experiments::metrics::surface::{self, SurfaceConfig};
use experiments::surface::figure::{self, SurfacePanel};
use experiments::surface::{SurfaceOptions, SurfaceOutcome, SurfaceRunSummary, read_finished, run_surface_batch};
use experiments::train::{Experiment, RunConfig};

#[derive(Parser)]
#[command(about = "The surface scenario: train every design in d dimensions, deploy, judge on the level sphere")]
struct Args {
    /// The state's dimension: `configs/<profile>/surface-<dim>d/` holds the designs.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(3..=4))]
    dim: u32,
    #[command(flatten)]
    common: Common,
    /// Deployment episodes per plane schedule.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=65536))]
    episodes: u32,
    /// The threads a batch's seeds are spread over (changes no number).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    agent_threads: Option<u64>,
}

fn main() -> Result<()> {
    sac_flow::flush_denormals();
    let args = Args::parse();
    let scenario = format!("surface-{}d", args.dim);
    let (seeds, device) = args.common.check("--dim", &scenario)?;
    let dir = args.common.configs.join(&args.common.profile).join(&scenario);
    let designs = designs(&dir, SCENARIO_FILE, args.common.design.as_deref())?;
    // Every config built and checked, and every run folder looked at, before any work.
    let mut plan: Vec<(String, Vec<(Experiment, PathBuf)>)> = Vec::new();
    let mut plan_experiment: Option<Experiment> = None;
    for design in &designs {
        let run = RunConfig::from_profile(&dir, design).map_err(|e| anyhow!(e))?;
        let experiment =
            Experiment::new(&run).map_err(|e| anyhow!("{}: {e}", dir.join(format!("{design}.json")).display()))?;
        if experiment.config().env.dim != args.dim as usize {
            bail!(
                "{}: env.dim is {}, but the folder is {scenario}",
                dir.join(format!("{design}.json")).display(),
                experiment.config().env.dim
            );
        }
        experiments::surface::surface_metrics(&experiment, SurfaceConfig::default())
            .map_err(|e| anyhow!("{design}: {e}"))?;
        let mut runs = Vec::new();
        for &seed in &seeds {
            let target = args.common.out.join(&scenario).join(design).join(format!("seed-{seed}"));
            if target.exists() && !args.common.force && !args.common.resume {
                bail!("{} exists: pass --resume to continue it, or --force to replace it", target.display());
            }
            runs.push((experiment.with_seed(seed), target));
        }
        plan_experiment.get_or_insert_with(|| experiment.clone());
        plan.push((design.clone(), runs));
    }
    static STOP: AtomicBool = AtomicBool::new(false);
    ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            eprintln!("\nsecond Ctrl-C: exiting now; the last checkpoint stays, and --resume continues from it");
            // SAFETY: `_exit` ends the process at once (libtorch's static destructors
            // must not run under a thread inside it).
            unsafe { libc::_exit(130) }
        }
        eprintln!(
            "\nCtrl-C (or SIGTERM): stopping after this step, keeping the checkpoint (Ctrl-C again to exit at once)"
        );
    })
    .context("cannot install the Ctrl-C handler")?;
    let report = |line: &str| eprintln!("{line}");
    let opts = SurfaceOptions {
        device,
        agent_threads: args.agent_threads.unwrap_or(1) as usize,
        resume: args.common.resume,
        episodes: args.episodes as usize,
        metrics: SurfaceConfig::default(),
        report: &report,
        stop: &STOP,
    };
    let mut table: Vec<(String, SurfaceRunSummary)> = Vec::new();
    for (design, runs) in plan {
        eprintln!("{scenario} / {design}: seeds {:?}", seeds);
        // With --force, each run is made beside the one it replaces.
        let runs: Vec<(Experiment, PathBuf, PathBuf)> = runs
            .into_iter()
            .map(|(e, target)| {
                let made = if args.common.force && target.exists() { partial_dir(&target) } else { target.clone() };
                (e, made, target)
            })
            .collect();
        for (_, made, target) in &runs {
            if made != target && made.exists() {
                std::fs::remove_dir_all(made).with_context(|| format!("cannot remove {}", made.display()))?;
            }
        }
        let batch: Vec<(Experiment, PathBuf)> = runs.iter().map(|(e, made, _)| (e.clone(), made.clone())).collect();
        let outcomes = run_surface_batch(&batch, &opts).map_err(|e| anyhow!("{design}: {e}"))?;
        for ((_, made, target), outcome) in runs.iter().zip(outcomes) {
            match outcome {
                SurfaceOutcome::Done(summary) => {
                    if made != target {
                        replace_run(made, target)?;
                    }
                    table.push((design.clone(), summary));
                }
                SurfaceOutcome::Stopped => {
                    eprintln!("stopped: {} keeps its latest checkpoint; --resume continues it", made.display());
                    return Ok(());
                }
            }
        }
    }
    print_table(&scenario, &table);
    // One comparison figure per seed, of every design's finished run in the
    // scenario's folder (read back from its files), so a batch of one design does
    // not replace the other designs' columns.
    let first = plan_experiment.ok_or_else(|| anyhow!("no design ran"))?;
    let metrics = experiments::surface::surface_metrics(&first, SurfaceConfig::default()).map_err(|e| anyhow!(e))?;
    let (center, radius) = metrics.sphere();
    let every_design = experiments::cli::designs(&dir, SCENARIO_FILE, None)?;
    for &seed in &seeds {
        let mut finished = Vec::new();
        for design in &every_design {
            let run = args.common.out.join(&scenario).join(design).join(format!("seed-{seed}"));
            if let Some((summary, deployments)) = read_finished(&run, &metrics).map_err(|e| anyhow!(e))? {
                finished.push((design, summary, deployments));
            }
        }
        let mut panels = Vec::new();
        for (design, summary, deployments) in &finished {
            for (d, judged) in deployments.iter().zip(&summary.deployments) {
                let label = if d.name == "fixed" { design.to_string() } else { format!("{design} ({})", d.name) };
                panels.push(SurfacePanel {
                    label,
                    deployment: &d.deployment,
                    points: metrics.points(),
                    covered: &d.covered,
                    summary: &judged.summary,
                });
            }
        }
        if panels.is_empty() {
            continue;
        }
        let path = args.common.out.join(&scenario).join(format!("compare-seed-{seed}.png"));
        let title =
            format!("{scenario}, seed {seed}: {} deployment episodes per design, deterministic policy", args.episodes);
        figure::draw(&path, &title, center, radius, &panels).map_err(|e| anyhow!(e))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn print_table(scenario: &str, rows: &[(String, SurfaceRunSummary)]) {
    println!("\n{scenario}: the policy's mean action and its sampled actions, simulator dynamics\n");
    println!("{}", surface::TABLE_HEADER);
    for (design, s) in rows {
        for row in surface::table_rows(design, s) {
            println!("{row}");
        }
    }
}
