//! Theorem 1's terms on rollouts: claim 1 is a Taylor bound that must hold on
//! every transition of any policy, and the scripted controller must follow the
//! level set.

mod common;

use experiments::theory::{self, RolloutConfig};

fn learner(run: &experiments::config::RunConfig) -> sac_flow::Sac {
    let obs_dim = run.env.obs_dim();
    sac_flow::Sac::new(run.learner.clone(), obs_dim, 2, tch::Device::Cpu).unwrap()
}

#[test]
fn claim_1_holds_on_every_transition_and_the_scripted_controller_follows_the_level_set() {
    sac_flow::flush_denormals();
    let run = common::tiny("vector_field", false).resolved().unwrap();
    let mut sac = learner(&run);
    let rollout = RolloutConfig { envs: 8, steps: 300, burn_in: 50 };
    let r = theory::check(&run, &mut sac, rollout).unwrap();
    // L_Ψ ≥ G² + H for the bump σ = 0.12: G = e^{-1/2}/σ, H = 1/σ².
    let sigma = 0.12_f64;
    assert!(r.l_psi >= (-0.5_f64).exp().powi(2) / sigma.powi(2) + 1.0 / sigma.powi(2) - 1e-3, "{}", r.l_psi);
    for terms in [&r.policy, &r.manifold_controller] {
        assert_eq!(terms.transitions, 8 * 300);
        assert_eq!(terms.claim1_share, 1.0, "a Taylor remainder above its bound: {terms:?}");
        assert!((terms.mean_remainder - (terms.mean_alignment + terms.mean_delta_psi)).abs() < 1e-9);
    }
    // π_U moves along W∇U (v_0 > 0) and stays near U = U_mid.
    let c = &r.manifold_controller;
    assert!(r.v0 > 0.1 && c.mean_rotation > 0.9 * c.mean_abs_rotation, "{c:?}");
    assert!(c.off_manifold[2] < 0.05, "π_U off the level set by 0.2 on {} of its steps", c.off_manifold[2]);
    // Its median level is U_mid, and the quartiles are ordered.
    assert!((c.u_quartiles[1] - r.u_mid).abs() < 0.02, "π_U runs at U = {:?}, not {}", c.u_quartiles, r.u_mid);
    for q in [&c.u_quartiles, &r.policy.u_quartiles] {
        assert!(q[0] <= q[1] && q[1] <= q[2], "{q:?}");
    }
    assert_eq!(r.claim3.len(), 3);
    assert_eq!(r.corollary1.1, r.v0);
    // The same run and seed give the same report.
    let again = theory::check(&run, &mut learner(&run), rollout).unwrap();
    assert_eq!(serde_json::to_string(&again).unwrap(), serde_json::to_string(&r).unwrap());
}

#[test]
fn only_pure_exploration_vector_field_runs_are_checked() {
    let rollout = RolloutConfig { envs: 2, steps: 10, burn_in: 0 };
    let goal = common::tiny("vector_field", true).resolved().unwrap();
    let e = theory::check(&goal, &mut learner(&goal), rollout).unwrap_err().to_string();
    assert!(e.contains("pure exploration"), "{e}");
    let baseline = common::tiny("state_intrinsic", false).resolved().unwrap();
    let e = theory::check(&baseline, &mut learner(&baseline), rollout).unwrap_err().to_string();
    assert!(e.contains("vector-field reward"), "{e}");
}

#[test]
fn the_command_refuses_what_is_not_a_finished_run_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_frontier-theory")).arg(tmp.path()).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not a finished run") && err.contains(&*tmp.path().to_string_lossy()), "{err}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_frontier-theory"))
        .args(["--steps", "0"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--steps"));
}
