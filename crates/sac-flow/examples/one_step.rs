//! SAC on a one-step task with a known best action, trained online with both
//! actors: the tanh-Gaussian and a small normalizing flow.
//!
//! Each round the agent sees 64 states `s ∈ [−1, 1]²`, samples its actions, is paid
//! `r = −100·‖a − a*(s)‖²` with `a*(s) = 0.08·(s₀, −s₁)`, and the episode ends
//! (every transition is terminal, so the critic learns `r` itself). Then it makes
//! 64 updates. A random policy's actions are about 0.08 from the best; the printout
//! shows the deterministic policy's mean distance on held-out states as it learns.
//! The example fails (exit status 1) when either actor ends farther than 0.02 from
//! the best action: `cargo xtask test` runs it as a check that SAC learns.
//!
//! ```sh
//! cargo xtask example one_step                                  # in a checkout: sets libtorch up first
//! cargo run --release -p frontier-sac-flow --example one_step   # with your own libtorch: see the crate's README
//! ```

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use sac_flow::{ActorConfig, FlowConfig, ReplayBuffer, Sac, SacConfig};
use tch::Device;

/// Environments stepped, and updates made, per round.
const BATCH: usize = 64;
const ROUNDS: usize = 40;

fn best(s: &[f32]) -> [f32; 2] {
    [0.08 * s[0], -0.08 * s[1]]
}

/// The largest final mean distance to the best action that counts as learned: a
/// quarter of a random policy's.
const LEARNED: f32 = 0.02;

fn main() -> Result<(), sac_flow::SacError> {
    tch::set_num_threads(1);
    let mut failed = Vec::new();
    for (name, actor) in [
        ("tanh-Gaussian", ActorConfig::Gaussian { hidden: 64 }),
        ("flow, 2 blocks", ActorConfig::Flow(FlowConfig { blocks: 2, hidden: 64, embed: 16, ..FlowConfig::default() })),
    ] {
        // Learning rates for a short run (Table 1's are for ≈ 500 000 updates).
        let config = SacConfig {
            actor,
            critic_hidden: 64,
            actor_lr: 3e-4,
            critic_lr: 1e-3,
            alpha_lr: 1e-3,
            tau: 0.005,
            initial_alpha: 0.01,
            replay_capacity: 100_000,
            seed: 3,
            ..SacConfig::paper()
        };
        let minibatch = config.batch_size;
        let mut sac = Sac::new(config, 2, 2, Device::Cpu)?;
        let mut replay = ReplayBuffer::new(100_000, 2, 2, 4)?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let held_out: Vec<f32> = (0..2 * 256).map(|_| rng.random_range(-0.9..0.9)).collect();
        println!("{name}:");
        let start = Instant::now();
        let mut last = f32::INFINITY;
        for round in 1..=ROUNDS {
            let obs: Vec<f32> = (0..2 * BATCH).map(|_| rng.random_range(-1.0..1.0)).collect();
            let actions = sac.act(&obs, false)?;
            let rewards: Vec<f32> =
                obs.chunks(2).zip(actions.chunks(2)).map(|(s, a)| -100.0 * distance(a, s).powi(2)).collect();
            replay.push_batch(&obs, &actions, &rewards, &obs, &[true; BATCH], &[false; BATCH])?;
            let mut stats = None;
            for _ in 0..BATCH {
                stats = Some(sac.update(&replay.sample(minibatch, Device::Cpu)?)[0]);
            }
            if round % 8 == 0 || round == 1 {
                let acts = sac.act(&held_out, true)?;
                let err = held_out.chunks(2).zip(acts.chunks(2)).map(|(s, a)| distance(a, s)).sum::<f32>() / 256.0;
                last = err;
                let st = stats.expect("at least one update per round");
                println!(
                    "  {:>5} updates: distance to the best action {err:.4}, α {:.4}, critic loss {:.4}",
                    sac.updates(),
                    st.alpha,
                    st.critic_loss
                );
            }
        }
        println!("  {:.1} updates/s", sac.updates() as f64 / start.elapsed().as_secs_f64());
        if last.is_nan() || last > LEARNED {
            failed.push(format!("{name}: final distance {last:.4} > {LEARNED}"));
        }
    }
    if !failed.is_empty() {
        eprintln!("SAC did not learn the one-step task: {}", failed.join("; "));
        std::process::exit(1);
    }
    Ok(())
}

/// `‖a − a*(s)‖`.
fn distance(a: &[f32], s: &[f32]) -> f32 {
    let t = best(s);
    ((a[0] - t[0]).powi(2) + (a[1] - t[1]).powi(2)).sqrt()
}
