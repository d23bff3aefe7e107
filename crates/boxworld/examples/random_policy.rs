//! A batch of goal-directed box worlds under uniformly random actions, with the
//! vector-field reward: its throughput, and what one episode returned.
//!
//! ```sh
//! cargo run --release -p frontier-boxworld --example random_policy               # 4096 environments
//! cargo run --release -p frontier-boxworld --example random_policy -- 65536 200  # N, batch steps
//! ```

use std::process::ExitCode;
use std::time::Instant;

use boxworld::{Batch, BoxWorldConfig, EpisodeStats, TaskConfig};
use oracle::OracleConfig;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use shaping::ShapingConfig;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (n, steps) = match (arg(&args, 0, "N", 4096), arg(&args, 1, "STEPS", 300)) {
        (Ok(n), Ok(steps)) => (n, steps),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("error: {e}\nusage: random_policy [N] [STEPS]");
            return ExitCode::FAILURE;
        }
    };
    // This thread steps the batch in a loop, so it joins rayon's pool as one of its
    // threads: a step of more than one chunk then starts on it at once, instead of
    // waking a pool thread and sleeping until that one is done.
    if let Err(e) = rayon::ThreadPoolBuilder::new().use_current_thread().build_global() {
        eprintln!("error: rayon's thread pool: {e}");
        return ExitCode::FAILURE;
    }
    let config = BoxWorldConfig { task: TaskConfig::goal_directed(), ..Default::default() };
    let limit = config.action_limit;
    let oracle = OracleConfig::goal_directed().build().expect("the built-in layout is valid");
    let reward = ShapingConfig::vector_field().build(2).expect("the built-in design is valid");
    let mut batch = match Batch::new(config, oracle, reward, n, 0) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let mut actions = vec![0.0_f32; 2 * n];
    // Environment 0's first finished episode, and every finished episode's return.
    let (mut first, mut returns): (Option<EpisodeStats>, Vec<f32>) = (None, Vec::new());
    let mut stepping = 0.0;
    for _ in 0..steps {
        actions.iter_mut().for_each(|a| *a = rng.random_range(-limit..limit));
        let start = Instant::now();
        batch.step(&actions).expect("finite actions of the right length");
        stepping += start.elapsed().as_secs_f64();
        for (k, e) in batch.episodes().iter().enumerate() {
            if let Some(e) = e {
                returns.push(e.base_return + e.shaping_return);
                if k == 0 && first.is_none() {
                    first = Some(*e);
                }
            }
        }
    }
    let transitions = (n * steps) as f64;
    println!(
        "{n} environments × {steps} steps on {} thread{}: {:.1} M env steps/s ({:.3} s stepping, random actions drawn outside the timer)",
        rayon::current_num_threads(),
        if rayon::current_num_threads() == 1 { "" } else { "s" },
        transitions / stepping / 1e6,
        stepping
    );
    match first {
        Some(e) => println!(
            "environment 0's first episode: {} steps, {}, return {:+.3} (task {:+.3}, shaping {:+.3}), {} steps in the band, {} unsafe",
            e.length,
            if e.terminated { "reached the goal" } else { "ran out of time" },
            e.base_return + e.shaping_return,
            e.base_return,
            e.shaping_return,
            e.band_transitions,
            e.unsafe_transitions
        ),
        None => println!("environment 0 finished no episode in {steps} steps"),
    }
    if !returns.is_empty() {
        let mean = returns.iter().sum::<f32>() / returns.len() as f32;
        println!("{} finished episodes, mean return {mean:+.3}", returns.len());
    }
    ExitCode::SUCCESS
}

/// The `i`-th positional argument as a positive count, or `default`.
fn arg(args: &[String], i: usize, name: &str, default: usize) -> Result<usize, String> {
    match args.get(i) {
        None => Ok(default),
        Some(a) => match a.parse::<usize>() {
            Ok(v) if v > 0 => Ok(v),
            _ => Err(format!("{name} must be a positive whole number, got {a:?}")),
        },
    }
}
