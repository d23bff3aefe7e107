//! `frontier-loop`: the deploy → collect → retrain loop of `docs/frontier-loop.md`
//! for each design and seed, from the same first dataset per seed, with one
//! folder per loop (`rounds.csv`, `summary.json`, the datasets, a figure and a
//! Rerun recording) and a figure and a recording of the three designs per seed. `cargo xtask reproduce frontier-loop` runs it with libtorch set up.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::Parser;
use experiments::cli::{Common, designs, partial_dir, replace_run};
use experiments::error::RunError;
use experiments::frontier::{self, LoopConfig, LoopObserver, Round};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Parser)]
#[command(about = "Run the deploy → collect → retrain loop for each design: the known region round by round")]
struct Args {
    /// `pure-exploration` or `goal-directed` (a folder of the profile's `frontier-loop/`).
    #[arg(long, default_value = "pure-exploration")]
    task: String,
    #[command(flatten)]
    common: Common,
}

/// Progress of one loop on the terminal: lines above a bar of the current
/// round's training.
struct Terminal {
    bar: ProgressBar,
}

impl LoopObserver for Terminal {
    fn line(&mut self, line: &str) {
        self.bar.suspend(|| eprintln!("   {line}"));
        self.bar.reset();
    }

    fn train_step(&mut self, env_steps: usize, total: usize) {
        self.bar.set_length(total as u64);
        self.bar.set_position(env_steps as u64);
    }

    fn stop(&self) -> bool {
        STOP.load(Ordering::SeqCst)
    }
}

/// Set by `Ctrl-C` or SIGTERM: the loop gives its round in progress up.
static STOP: AtomicBool = AtomicBool::new(false);

/// A loop's result, with a stop told apart from a failure: a stopped loop exits
/// with status 130 after saying what was kept.
fn finish(result: Result<Vec<Round>, RunError>, dir: &std::path::Path) -> Result<Vec<Round>> {
    match result {
        Err(e @ RunError::LoopStopped { .. }) => {
            eprintln!("interrupted: {e}");
            std::process::exit(130);
        }
        r => r.map_err(|e| anyhow!(e)).with_context(|| format!("loop {}", dir.display())),
    }
}

fn main() -> Result<()> {
    // Flush-to-zero before any thread starts (rayon's pool, libtorch's), so that
    // every thread doing arithmetic inherits one floating-point mode and no
    // number depends on which computation happened to run first.
    sac_flow::flush_denormals();
    let args = Args::parse();
    let (seeds, device) = args.common.check("--task", &args.task)?;
    let dir = args.common.configs.join(&args.common.profile).join("frontier-loop").join(&args.task);
    if !dir.is_dir() {
        bail!(
            "no frontier-loop configs for task `{}` in profile `{}`: {} does not exist",
            args.task,
            args.common.profile,
            dir.display()
        );
    }
    let designs = designs(&dir, frontier::LOOP_FILE, args.common.design.as_deref())?;
    let designs: Vec<&str> = designs.iter().map(String::as_str).collect();
    // Every config is read and checked, and every target folder, before any work.
    let mut plan = Vec::new();
    for design in &designs {
        let config = LoopConfig::from_profile(&dir, design).map_err(|e| anyhow!(e))?;
        for &seed in &seeds {
            let target =
                args.common.out.join("frontier-loop").join(&args.task).join(design).join(format!("seed-{seed}"));
            if target.exists() && !args.common.force && !args.common.resume {
                bail!(
                    "{} exists: pass --resume to continue it from its last finished round, or --force to replace it",
                    target.display()
                );
            }
            // Every loop `--resume` continues or keeps, finished or not, must be the
            // loop this config makes: checked for all of them before any work.
            if args.common.resume {
                for made in [&target, &partial_dir(&target)] {
                    frontier::same_config(made, &config).map_err(|e| anyhow!(e))?;
                }
            }
            plan.push((seed, *design, config.clone(), target));
        }
    }
    ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            eprintln!("\nsecond Ctrl-C: exiting now; the finished rounds stay, and --resume continues after them");
            // `_exit`, not `exit`: the main thread may be inside libtorch, whose
            // static destructors must not run under it.
            // SAFETY: `_exit` ends the process at once; nothing runs after it.
            unsafe { libc::_exit(130) }
        }
        eprintln!("\nCtrl-C (or SIGTERM): giving the round in progress up; the finished rounds stay (Ctrl-C again to exit at once)");
    })
    .context("cannot install the Ctrl-C handler")?;
    let start = Instant::now();
    for &seed in &seeds {
        let mut done: Vec<(&str, Vec<Round>)> = Vec::new();
        for (_, design, config, target) in plan.iter().filter(|p| p.0 == seed) {
            let name = format!("frontier-loop/{}/{design}/seed-{seed}", args.task);
            eprintln!("== {name} → {}", target.display());
            let bar = ProgressBar::new(0);
            bar.set_style(
                ProgressStyle::with_template("   [{elapsed_precise}] {wide_bar:.cyan/blue} {human_pos}/{human_len} env steps ({per_sec}, ETA {eta})")
                    .expect("the progress template is valid"),
            );
            let mut terminal = Terminal { bar };
            // A loop runs in `seed-<k>.partial` and moves into place when complete, so a
            // replaced loop stays until its replacement is.
            let partial = partial_dir(target);
            if args.common.resume && target.join("summary.json").is_file() && !partial.exists() {
                eprintln!("   finished in {}, kept", target.display());
                // Read back (every round is finished) for the seed's figure.
                let rounds = finish(frontier::run_loop(config, seed, device, target, &mut terminal, true), target)?;
                done.push((design, rounds));
                continue;
            }
            if partial.exists() && !args.common.resume {
                std::fs::remove_dir_all(&partial).with_context(|| format!("cannot remove {}", partial.display()))?;
            }
            let t0 = Instant::now();
            let rounds = finish(
                frontier::run_loop(config, seed, device, &partial, &mut terminal, args.common.resume),
                &partial,
            )?;
            terminal.bar.finish_and_clear();
            experiments::output::figures::frontier_rounds(
                &partial.join("rounds.png"),
                &name,
                config,
                &[(design, &rounds[..])],
            )
            .map_err(|e| anyhow!(e))?;
            experiments::frontier::record::write(
                &partial.join("recording.rrd"),
                &name,
                config,
                &[(design, &rounds[..])],
            )
            .map_err(|e| anyhow!(e))?;
            replace_run(&partial, target)?;
            eprintln!("   done in {:.0} s", t0.elapsed().as_secs_f64());
            done.push((design, rounds));
        }
        if designs.len() > 1 && done.len() == designs.len() {
            let config = &plan.iter().find(|p| p.0 == seed).expect("a planned loop").2;
            let path = args.common.out.join("frontier-loop").join(&args.task).join(format!("rounds-seed-{seed}.png"));
            let panels: Vec<(&str, &[Round])> = done.iter().map(|(d, r)| (*d, r.as_slice())).collect();
            experiments::output::figures::frontier_rounds(
                &path,
                &format!("frontier loop, {}, seed {seed}", args.task),
                config,
                &panels,
            )
            .map_err(|e| anyhow!(e))?;
            let recording = path.with_file_name(format!("recording-seed-{seed}.rrd"));
            experiments::frontier::record::write(
                &recording,
                &format!("frontier loop, {}, seed {seed}", args.task),
                config,
                &panels,
            )
            .map_err(|e| anyhow!(e))?;
            eprintln!("== figure: {}\n== recording: {}", path.display(), recording.display());
        }
    }
    eprintln!("== all loops done in {:.0} s", start.elapsed().as_secs_f64());
    Ok(())
}
