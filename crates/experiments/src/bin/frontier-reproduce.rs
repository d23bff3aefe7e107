//! `frontier-reproduce <scenario>`: trains both reward designs of a scenario,
//! evaluates the frozen policies on the simulator and the "real" dynamics, and
//! writes one run directory per design and seed. `cargo xtask reproduce` runs it
//! with libtorch set up.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use boxworld::Dynamics;
use clap::Parser;
use experiments::train::{RunConfig, evaluate, train};
use glam::Vec2;

#[derive(Parser)]
#[command(about = "Reproduce a scenario of the paper: train both reward designs, evaluate, write the results")]
struct Args {
    /// `pure-exploration` (more scenarios come with their configs).
    scenario: String,
    /// Config profile: a folder of `configs/`.
    #[arg(long, default_value = "default")]
    profile: String,
    /// Number of seeds.
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    /// The first seed (runs `first_seed, …, first_seed + seeds − 1`).
    #[arg(long, default_value_t = 0)]
    first_seed: u64,
    /// Output folder.
    #[arg(long, default_value = "runs")]
    out: PathBuf,
    /// `cpu`, `cuda` or `auto`.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Replace existing run directories.
    #[arg(long)]
    force: bool,
    /// The repository's `configs/` folder.
    #[arg(long, default_value = "configs")]
    configs: PathBuf,
}

const DESIGNS: [&str; 2] = ["vector-field", "state-intrinsic"];

fn main() -> Result<()> {
    let args = Args::parse();
    let device = sac_flow::parse_device(&args.device)?;
    let dir = args.configs.join(&args.profile).join(&args.scenario);
    if !dir.is_dir() {
        bail!("no configs for scenario `{}` in profile `{}`: {} does not exist", args.scenario, args.profile, dir.display());
    }
    for design in DESIGNS {
        let path = dir.join(format!("{design}.json"));
        let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        let base: RunConfig = serde_json::from_str(&text).with_context(|| format!("{} is not a valid run config", path.display()))?;
        for seed in args.first_seed..args.first_seed + args.seeds {
            let run_dir = args.out.join(&args.scenario).join(design).join(format!("seed-{seed}"));
            if run_dir.exists() && !args.force {
                bail!("{} exists: pass --force to replace it", run_dir.display());
            }
            let mut run = base.clone();
            run.train.seed = seed;
            run.learner.seed = seed;
            run_one(&run, &run_dir, design, device)?;
        }
    }
    Ok(())
}

fn run_one(run: &RunConfig, dir: &Path, design: &str, device: tch::Device) -> Result<()> {
    let start = Instant::now();
    eprintln!("== {design}, seed {} → {}", run.train.seed, dir.display());
    let trained = train(run, device, |p| {
        let s = &p.summary;
        eprintln!(
            "   updates {:>6}  env steps {:>7}  coverage {:.2}  parking {}  unsafe {:.3}  |v_t| {}  ({:.0} s)",
            p.updates,
            p.env_steps,
            s.coverage,
            s.parking_index.map_or("-".into(), |x| format!("{x:.2}")),
            s.unsafe_rate,
            s.tangential_speed_abs.map_or("-".into(), |x| format!("{x:.3}")),
            start.elapsed().as_secs_f64()
        );
    })
    .map_err(|e| anyhow::anyhow!(e))?;
    if dir.exists() {
        std::fs::remove_dir_all(dir)?;
    }
    std::fs::create_dir_all(dir.join("eval"))?;
    std::fs::write(dir.join("config.json"), serde_json::to_string_pretty(run)?)?;
    let mut curve = String::from("updates,env_steps,coverage,parking_index,unsafe_rate,tangential_speed_abs,success_rate\n");
    for p in &trained.curve {
        let s = &p.summary;
        let opt = |x: Option<f64>| x.map_or(String::new(), |x| x.to_string());
        writeln!(curve, "{},{},{},{},{},{},{}", p.updates, p.env_steps, s.coverage, opt(s.parking_index), s.unsafe_rate, opt(s.tangential_speed_abs), s.success_rate)?;
    }
    std::fs::write(dir.join("train_metrics.csv"), curve)?;
    trained.sac.save(&dir.join("checkpoints").join("final"))?;
    let oracle = run.oracle.build()?;
    let shaping = run.shaping.build(2)?;
    let mut csv = String::from("dynamics,episode,step,x,y,x_next,y_next,reward_base,reward_shaping,terminated,truncated\n");
    let mut summaries = serde_json::Map::new();
    for (name, dynamics) in [("simulator", Dynamics::Simulator), ("real", Dynamics::Real)] {
        let experiments::train::Evaluation { summary, episodes, states } = evaluate(run, &trained.sac, dynamics).map_err(|e| anyhow::anyhow!(e))?;
        for (ep, (traj, metrics)) in states.iter().zip(&episodes).enumerate() {
            for (k, w) in traj.windows(2).enumerate() {
                let (s, sn): (Vec2, Vec2) = (w[0], w[1]);
                let (base, _) = run.env.task.base_reward(s, sn);
                let last = k + 2 == traj.len();
                let (term, trunc) = (last && metrics.reached_goal, last && !metrics.reached_goal && traj.len() > run.env.horizon as usize);
                writeln!(csv, "{name},{ep},{k},{},{},{},{},{base},{},{},{}", s.x, s.y, sn.x, sn.y, shaping.reward_2d(&oracle, s, sn), term as u8, trunc as u8)?;
            }
        }
        eprintln!("   {name}: {}", serde_json::to_string(&summary)?);
        summaries.insert(name.into(), serde_json::to_value(summary)?);
    }
    summaries.insert("wall_time_s".into(), start.elapsed().as_secs_f64().into());
    std::fs::write(dir.join("eval").join("trajectories.csv"), csv)?;
    std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&summaries)?)?;
    Ok(())
}
