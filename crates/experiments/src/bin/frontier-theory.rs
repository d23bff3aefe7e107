//! `frontier-theory`: Theorem 1 (claims 1–3) and Corollary 1 of the paper on
//! trained pure-exploration vector-field runs, from long rollouts without
//! resets of each frozen policy and of a scripted controller that follows the
//! level set (`experiments::theory`). `cargo xtask theory RUN…` runs it with
//! libtorch set up.

use std::path::PathBuf;

use anyhow::{Result, anyhow, bail};
use clap::Parser;
use experiments::theory::{self, EPSILONS, RolloutConfig, TheoryReport};

#[derive(Parser)]
#[command(about = "Check Theorem 1 and Corollary 1 on trained pure-exploration vector-field runs")]
struct Args {
    /// Finished run folders (`runs/pure-exploration/vector-field/seed-<k>`).
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// Long rollouts per policy (environments that never reset).
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=4096))]
    envs: u32,
    /// Steps measured per rollout, after the burn-in.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..=65536))]
    steps: u32,
    /// Steps left out at the start of each rollout.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(0..=65536))]
    burn_in: u32,
    /// Also write every number as JSON to this file (refused if it exists, unless --force).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace --out if it exists.
    #[arg(long)]
    force: bool,
}

fn main() -> Result<()> {
    sac_flow::flush_denormals();
    let args = Args::parse();
    tch::set_num_threads(1);
    if let Some(out) = &args.out
        && out.exists()
        && !args.force
    {
        bail!("--out {}: exists; pass --force to replace it", out.display());
    }
    for dir in &args.runs {
        let finished = metrics::SummaryFile::read(&dir.join("summary.json")).is_ok_and(|s| s.finished().is_some());
        if !finished {
            bail!("{}: not a finished run (its summary.json is missing or says interrupted)", dir.display());
        }
    }
    let rollout = RolloutConfig { envs: args.envs as usize, steps: args.steps, burn_in: args.burn_in };
    let mut reports: Vec<(String, TheoryReport)> = Vec::new();
    for dir in &args.runs {
        let (run, mut sac) = theory::load_run(dir, tch::Device::Cpu).map_err(|e| anyhow!("{}: {e}", dir.display()))?;
        let report = theory::check(&run, &mut sac, rollout).map_err(|e| anyhow!("{}: {e}", dir.display()))?;
        eprintln!("{}: done", dir.display());
        reports.push((dir.display().to_string(), report));
    }
    print_tables(&reports, rollout);
    if let Some(out) = &args.out {
        let json: Vec<serde_json::Value> =
            reports.iter().map(|(run, r)| serde_json::json!({ "run": run, "report": r })).collect();
        metrics::files::write_atomic(out, serde_json::to_string_pretty(&json)?)?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}

/// `holds`: ✓ or a bold ✗.
fn mark(holds: bool) -> &'static str {
    if holds { "✓" } else { "**✗**" }
}

fn print_tables(reports: &[(String, TheoryReport)], rollout: RolloutConfig) {
    println!(
        "{} long rollouts of {} steps per policy after a burn-in of {}, simulator dynamics, deterministic policy.\n",
        rollout.envs, rollout.steps, rollout.burn_in
    );
    println!(
        "| run | L_Ψ | claim 1: share with \\|ε\\| ≤ (L_Ψ/2)‖Δ‖² | claim 2: \\|mean A + mean ΔΨ\\| | ≤ (L_Ψ/2)·E‖Δ‖² | v_0 (π_U) | v_max | Corollary 1: E[β⟨W∇U, Δ⟩] | ≥ v_0 |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (run, r) in reports {
        println!(
            "| {run} | {:.1} | {:.4} {} | {:.2e} | {:.3} {} | {:.4} | {:.4} | {:.4} | {} |",
            r.l_psi,
            r.policy.claim1_share,
            mark(r.policy.claim1_share == 1.0),
            r.claim2.0,
            r.claim2.1,
            mark(r.claim2.0 <= r.claim2.1),
            r.v0,
            r.v_max,
            r.corollary1.0,
            mark(r.corollary1.0 >= r.corollary1.1),
        );
    }
    println!();
    let mut header = String::from("| run |");
    for eps in EPSILONS {
        header.push_str(&format!(" μ(N_{eps}) | bound (Eq. 5) |"));
    }
    println!("{header}");
    println!("|---|{}", "---|---|".repeat(EPSILONS.len()));
    for (run, r) in reports {
        let mut line = format!("| {run} |");
        for &(_, mu, rhs) in &r.claim3 {
            let verdict = if rhs >= 1.0 { "vacuous (≥ 1)".to_string() } else { mark(mu <= rhs).to_string() };
            line.push_str(&format!(" {mu:.3} | {rhs:.3} {verdict} |"));
        }
        println!("{line}");
    }
    println!();
    println!("| run | U_mid | U(s), policy: median [25 %, 75 %] | U(s), π_U: median [25 %, 75 %] |");
    println!("|---|---|---|---|");
    for (run, r) in reports {
        let [p, c] = [&r.policy.u_quartiles, &r.manifold_controller.u_quartiles];
        println!(
            "| {run} | {:.2} | {:.3} [{:.3}, {:.3}] | {:.3} [{:.3}, {:.3}] |",
            r.u_mid, p[1], p[0], p[2], c[1], c[0], c[2]
        );
    }
}
