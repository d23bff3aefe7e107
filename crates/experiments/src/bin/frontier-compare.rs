//! `frontier-compare`: reward designs compared over seeds — each design's
//! interquartile mean with its 95 % stratified bootstrap interval for every
//! metric of the scenario (`comparison.md`), those intervals drawn
//! (`intervals.png`), the learning curves with their bands (`curves.png`) and
//! every design's visitation map on one page (`visitation.png`). `cargo xtask
//! compare` runs the grid and then this.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow, bail};
use clap::Parser;
use experiments::output::compare::{self, Source};
use metrics::Scenario;

#[derive(Parser)]
#[command(about = "Compare reward designs over seeds: IQM with 95 % bootstrap intervals, curves and visitation maps")]
struct Args {
    /// The scenario: `pure-exploration` or `goal-directed`.
    scenario: Scenario,
    /// Folders of runs as `frontier-reproduce` writes them
    /// (`<dir>/<scenario>/<design>/seed-<k>/`), each as `DIR` or `LABEL=DIR`
    /// (the label goes before its designs' names).
    #[arg(required = true)]
    runs: Vec<String>,
    /// Where the table and the figures go (created; files in it are replaced).
    #[arg(long)]
    out: PathBuf,
    /// Leave out the visitation maps (drawn for every design whose first seed
    /// has its `eval/trajectories.csv`; published results keep only summaries).
    #[arg(long)]
    no_maps: bool,
}

fn source(arg: &str) -> Result<Source> {
    let (label, dir) = match arg.split_once('=') {
        Some((label, dir)) => (label.to_string(), PathBuf::from(dir)),
        None => (String::new(), PathBuf::from(arg)),
    };
    if label.contains('/') {
        bail!("runs: the label of `{arg}` may not contain `/`");
    }
    if !dir.is_dir() {
        bail!("runs: `{}` is not a folder", dir.display());
    }
    Ok(Source { label, dir })
}

fn main() -> Result<()> {
    let args = Args::parse();
    let sources = args.runs.iter().map(|r| source(r)).collect::<Result<Vec<_>>>()?;
    let designs = compare::load(&sources, args.scenario).map_err(|e| anyhow!("{e}"))?;
    if designs.iter().all(|d| d.seeds.is_empty()) {
        bail!("runs: no finished {} run in {}", args.scenario, args.runs.join(", "));
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("--out {}: cannot create it", args.out.display()))?;
    let table = compare::table(&designs, args.scenario);
    let path = args.out.join("comparison.md");
    metrics::files::write_atomic(&path, &table).map_err(|e| anyhow!("{e}"))?;
    print!("{table}");
    compare::intervals_figure(&args.out.join("intervals.png"), &designs, args.scenario).map_err(|e| anyhow!("{e}"))?;
    compare::curves_figure(&args.out.join("curves.png"), &designs, args.scenario).map_err(|e| anyhow!("{e}"))?;
    if !args.no_maps {
        let left_out =
            compare::visitation_figure(&args.out.join("visitation.png"), &designs).map_err(|e| anyhow!("{e}"))?;
        if !left_out.is_empty() {
            println!("visitation.png leaves out (no eval/trajectories.csv): {}", left_out.join(", "));
        }
    }
    println!("\nwritten to {}", args.out.display());
    Ok(())
}
