//! Theorem 1 and Corollary 1 of the paper, measured on a trained policy: long
//! rollouts without resets of the frozen vector-field policy and of a scripted
//! controller `π_U` that follows the level set, on the simulator, with the
//! terms of the theorem averaged over the visited transitions after a burn-in
//! (an estimate of the stationary averages the theorem speaks of).
//!
//! With `φ = U(s) − U_mid`, `Ψ = log cosh φ` (the paper's `log cosh |φ|`; `cosh`
//! is even), `Δ = s′ − s` and the alignment term `A = α(s)⟨∇U(s), Δ⟩ =
//! −⟨∇Ψ(s), Δ⟩`:
//!
//! - **claim 1**, per transition: `ε = A + Ψ(s′) − Ψ(s)` is a Taylor remainder,
//!   `|ε| ≤ (L_Ψ/2)‖Δ‖²`, with `L_Ψ ≥ sup ‖∇²Ψ‖` the oracle's own bound
//!   (`oracle::CurvatureBounds::psi_curvature`);
//! - **claim 2**: `|mean A + mean ΔΨ| ≤ (L_Ψ/2)·E‖Δ‖²`;
//! - **claim 3**: `μ(N_ε) ≤ ((ρ̄_r^π − ρ̄_r^{π_U}) + (v_max − v_0) + |ε̄^π| +
//!   |ε̄^{π_U}|) / ((1 − b_ε)·v_max)` with `b_ε = 1 − tanh ε`, where `N_ε = {s :
//!   |φ(s)| ≥ ε}`, `v_0 = E_{π_U}⟨W∇U, Δ⟩`, `v_max` the larger of the two
//!   policies' `E|⟨W∇U, Δ⟩|`, and the base reward `r = 0` in pure exploration;
//! - **Corollary 1**: the policy's tangential reward `E[β(s)⟨W∇U, Δ⟩] ≥ v_0 − η`,
//!   `η = 0` in pure exploration (every policy's base reward is 0).
//!
//! The theorem is about an *optimal* policy; a trained one is an approximation,
//! so a claim that fails here says how far the training is from the optimum,
//! not that the theorem is wrong.

use boxworld::{Batch, BoxWorldConfig, Dynamics, TaskConfig};
use glam::Vec2;
use oracle::{AnyOracle, Oracle};
use sac_flow::{Sac, stream_seed};
use serde::Serialize;
use shaping::{Shaping, ShapingConfig, SkewMatrix};

use crate::config::RunConfig;
use crate::error::RunError;

/// How long the rollouts are.
#[derive(Debug, Clone, Copy)]
pub struct RolloutConfig {
    /// Environments (independent long rollouts) per policy.
    pub envs: usize,
    /// Steps measured per rollout, after the burn-in.
    pub steps: u32,
    /// Steps left out at the start of each rollout.
    pub burn_in: u32,
}

impl Default for RolloutConfig {
    fn default() -> Self {
        Self { envs: 16, steps: 2000, burn_in: 200 }
    }
}

/// The averages of one policy's transitions.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyTerms {
    /// Transitions measured.
    pub transitions: usize,
    /// `mean A`, the alignment term with unit weight.
    pub mean_alignment: f64,
    /// `mean (Ψ(s′) − Ψ(s))`.
    pub mean_delta_psi: f64,
    /// `ε̄ = mean (A + ΔΨ)`.
    pub mean_remainder: f64,
    /// `E‖Δ‖²`.
    pub mean_step_sq: f64,
    /// Share of transitions with `|ε| ≤ (L_Ψ/2)‖Δ‖²` (claim 1: all of them).
    pub claim1_share: f64,
    /// `E⟨W∇U(s), Δ⟩`.
    pub mean_rotation: f64,
    /// `E|⟨W∇U(s), Δ⟩|`.
    pub mean_abs_rotation: f64,
    /// `E[β(s)⟨W∇U(s), Δ⟩]`, the tangential reward with unit weight.
    pub mean_beta_rotation: f64,
    /// `μ(N_ε)` for each `ε` of [`EPSILONS`].
    pub off_manifold: Vec<f64>,
    /// The 25 %, 50 % and 75 % quantiles of `U(s)` over the transitions: the
    /// level the policy runs at, to set against `U_mid`.
    pub u_quartiles: [f64; 3],
}

/// The `ε` of claim 3.
pub const EPSILONS: [f64; 3] = [0.05, 0.1, 0.2];

/// Theorem 1 and Corollary 1 on one trained run.
#[derive(Debug, Clone, Serialize)]
pub struct TheoryReport {
    /// `L_Ψ`, the oracle's bound on the curvature of `Ψ`.
    pub l_psi: f64,
    /// The level set's `U_mid`.
    pub u_mid: f64,
    /// The trained policy (deterministic actions).
    pub policy: PolicyTerms,
    /// The scripted controller `π_U`.
    pub manifold_controller: PolicyTerms,
    /// `v_0 = E_{π_U}⟨W∇U, Δ⟩`.
    pub v0: f64,
    /// `v_max`, the larger `E|⟨W∇U, Δ⟩|` of the two.
    pub v_max: f64,
    /// Claim 2: `|ε̄^π|` and its bound `(L_Ψ/2)·E_π‖Δ‖²`.
    pub claim2: (f64, f64),
    /// Claim 3: for each `ε`, `μ_π(N_ε)` and the right-hand side of Eq. 5.
    pub claim3: Vec<(f64, f64, f64)>,
    /// Corollary 1: `E_π[β⟨W∇U, Δ⟩]` and `v_0 − η` (`η = 0`).
    pub corollary1: (f64, f64),
}

/// Accumulates a policy's terms over its transitions.
struct Terms<'a> {
    oracle: &'a AnyOracle,
    w: &'a SkewMatrix,
    u_mid: f64,
    l_psi: f64,
    sums: [f64; 8],
    off: [usize; EPSILONS.len()],
    /// `U(s)` of every transition, for its quantiles.
    levels: Vec<f64>,
    n: usize,
}

impl<'a> Terms<'a> {
    fn new(oracle: &'a AnyOracle, w: &'a SkewMatrix, u_mid: f64, l_psi: f64) -> Self {
        Self { oracle, w, u_mid, l_psi, sums: [0.0; 8], off: [0; EPSILONS.len()], levels: Vec::new(), n: 0 }
    }

    fn add(&mut self, s: Vec2, sn: Vec2) {
        let (u, g) = self.oracle.value_grad_2d(s);
        let un = self.oracle.value(&sn.to_array());
        let (phi, phin) = (f64::from(u) - self.u_mid, f64::from(un) - self.u_mid);
        let psi = |p: f64| p.cosh().ln();
        let delta = sn - s;
        let (g64, d64) = (g.as_dvec2(), delta.as_dvec2());
        let align = (-phi).tanh() * g64.dot(d64);
        let dpsi = psi(phin) - psi(phi);
        let remainder = align + dpsi;
        let step_sq = d64.length_squared();
        let rot = self.w.apply_2d(g).as_dvec2().dot(d64);
        let beta = 1.0 - phi.tanh().abs();
        let holds = remainder.abs() <= self.l_psi / 2.0 * step_sq + 1e-9;
        for (sum, x) in self.sums.iter_mut().zip([
            align,
            dpsi,
            remainder,
            step_sq,
            f64::from(u8::from(holds)),
            rot,
            rot.abs(),
            beta * rot,
        ]) {
            *sum += x;
        }
        for (count, eps) in self.off.iter_mut().zip(EPSILONS) {
            *count += usize::from(phi.abs() >= eps);
        }
        self.levels.push(f64::from(u));
        self.n += 1;
    }

    fn finish(&self) -> PolicyTerms {
        let m = |i: usize| self.sums[i] / self.n.max(1) as f64;
        PolicyTerms {
            transitions: self.n,
            mean_alignment: m(0),
            mean_delta_psi: m(1),
            mean_remainder: m(2),
            mean_step_sq: m(3),
            claim1_share: m(4),
            mean_rotation: m(5),
            mean_abs_rotation: m(6),
            mean_beta_rotation: m(7),
            off_manifold: self.off.iter().map(|&c| c as f64 / self.n.max(1) as f64).collect(),
            u_quartiles: quartiles(&self.levels),
        }
    }
}

/// The 25 %, 50 % and 75 % quantiles of `xs`, each interpolated linearly
/// between the two nearest order statistics (NaN for no values).
fn quartiles(xs: &[f64]) -> [f64; 3] {
    if xs.is_empty() {
        return [f64::NAN; 3];
    }
    let mut sorted = xs.to_vec();
    sorted.sort_by(f64::total_cmp);
    [0.25, 0.5, 0.75].map(|q| {
        let at = q * (sorted.len() - 1) as f64;
        let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
        sorted[lo] + (at - lo as f64) * (sorted[hi] - sorted[lo])
    })
}

/// The scripted controller `π_U` of Assumption 3: a full step along `W∇U`,
/// then Newton steps from the point it reaches back onto the level set, so
/// that (but for the dynamics' noise) every step ends on `U = U_mid`.
fn manifold_action(oracle: &AnyOracle, w: &SkewMatrix, u_mid: f32, limit: f32, s: Vec2) -> Vec2 {
    let (_, g) = oracle.value_grad_2d(s);
    let mut p = s + w.apply_2d(g).normalize_or_zero() * limit;
    for _ in 0..4 {
        let (u, g) = oracle.value_grad_2d(p);
        let g2 = g.length_squared();
        if g2 > 1e-12 {
            p -= g * ((u - u_mid) / g2);
        }
    }
    (p - s).clamp(Vec2::splat(-limit), Vec2::splat(limit))
}

/// The skew matrix of `run`'s vector-field reward (its sign included).
fn run_w(run: &RunConfig) -> Result<SkewMatrix, RunError> {
    match &run.shaping {
        ShapingConfig::VectorField { w, reverse, .. } => {
            let w = w.build(2)?;
            Ok(if *reverse { w.negated() } else { w })
        }
        other => Err(RunError::ConfigFile {
            path: "config.json".into(),
            problem: format!("Theorem 1 is about the vector-field reward, this run has {other:?}"),
        }),
    }
}

/// A policy for [`roll`]: the environments' positions and observations in, their
/// actions out.
type Act<'a> = dyn FnMut(&[f32], &[f32]) -> Result<Vec<f32>, RunError> + 'a;

/// Rolls `act` (positions and observations in, actions out) for `rollout.steps`
/// steps after the burn-in, in `rollout.envs` environments that never reset, and
/// adds every measured transition to `terms`.
fn roll(
    run: &RunConfig,
    oracle: &AnyOracle,
    rollout: RolloutConfig,
    seed: u64,
    terms: &mut Terms<'_>,
    act: &mut Act<'_>,
) -> Result<(), RunError> {
    let total = rollout.burn_in + rollout.steps;
    let env = BoxWorldConfig { dynamics: Dynamics::Simulator, horizon: total, ..run.env.clone() };
    let mut batch = Batch::new(env, oracle.clone(), Shaping::None, rollout.envs, seed)?;
    for t in 0..total {
        let before = batch.positions().to_vec();
        let actions = act(&before, batch.obs())?;
        batch.step(&actions)?;
        if t < rollout.burn_in {
            continue;
        }
        let od = batch.obs_dim();
        for (k, fin) in batch.final_obs().chunks(od).enumerate() {
            terms.add(Vec2::new(before[2 * k], before[2 * k + 1]), Vec2::new(fin[0], fin[1]));
        }
    }
    Ok(())
}

/// Theorem 1 and Corollary 1 on the trained policy `sac` of `run` (pure
/// exploration, vector-field reward), against the scripted `π_U`.
pub fn check(run: &RunConfig, sac: &mut Sac, rollout: RolloutConfig) -> Result<TheoryReport, RunError> {
    if run.env.task != TaskConfig::PureExploration {
        return Err(RunError::ConfigFile {
            path: "config.json".into(),
            problem: "Theorem 1 is checked in pure exploration, where the base reward is 0 for every policy".into(),
        });
    }
    let experiment = crate::train::Experiment::new(run)?;
    let oracle = experiment.oracle();
    let w = run_w(run)?;
    let bounds = oracle.curvature_bounds().ok_or_else(|| RunError::ConfigFile {
        path: "config.json".into(),
        problem: "the oracle has no curvature bound, so L_Ψ is unknown".into(),
    })?;
    let l_psi = f64::from(bounds.psi_curvature());
    let u_mid = run.u_mid();
    let limit = run.env.action_limit;
    let mut policy = Terms::new(oracle, &w, f64::from(u_mid), l_psi);
    roll(run, oracle, rollout, stream_seed(run.train.seed, "theory", 0), &mut policy, &mut |_, obs| {
        Ok(sac_flow::guarded("acting", || sac.act(obs, true))?)
    })?;
    let mut controller = Terms::new(oracle, &w, f64::from(u_mid), l_psi);
    roll(run, oracle, rollout, stream_seed(run.train.seed, "theory", 1), &mut controller, &mut |pos, _| {
        Ok(pos
            .chunks(2)
            .flat_map(|p| manifold_action(oracle, &w, u_mid, limit, Vec2::new(p[0], p[1])).to_array())
            .collect())
    })?;
    let (p, c) = (policy.finish(), controller.finish());
    let v0 = c.mean_rotation;
    let v_max = p.mean_abs_rotation.max(c.mean_abs_rotation);
    let claim3 = EPSILONS
        .iter()
        .zip(&p.off_manifold)
        .map(|(&eps, &mu)| {
            let rhs = ((v_max - v0) + p.mean_remainder.abs() + c.mean_remainder.abs()) / (eps.tanh() * v_max);
            (eps, mu, rhs)
        })
        .collect();
    Ok(TheoryReport {
        l_psi,
        u_mid: f64::from(u_mid),
        claim2: (p.mean_remainder.abs(), l_psi / 2.0 * p.mean_step_sq),
        corollary1: (p.mean_beta_rotation, v0),
        claim3,
        v0,
        v_max,
        policy: p,
        manifold_controller: c,
    })
}

/// The config of the run in `dir` (its `config.json`), with that file's path.
pub fn load_config(dir: &std::path::Path) -> Result<(RunConfig, std::path::PathBuf), RunError> {
    let path = crate::output::rundir::RunDir::at(dir).config();
    let text = std::fs::read_to_string(&path).map_err(|e| RunError::io(&path, e))?;
    let value = metrics::files::parse_json(&text)
        .map_err(|e| RunError::ConfigFile { path: path.clone(), problem: format!("not valid JSON: {e}") })?;
    let run: RunConfig =
        crate::config::from_json(value).map_err(|problem| RunError::ConfigFile { path: path.clone(), problem })?;
    Ok((run, path))
}

/// The config and the final learner of the finished run in `dir` (its
/// `config.json` and `checkpoints/final/`, checked against its manifest).
pub fn load_run(dir: &std::path::Path, device: tch::Device) -> Result<(RunConfig, Sac), RunError> {
    let (run, _) = load_config(dir)?;
    let final_ = crate::output::rundir::RunDir::at(dir).checkpoint("final");
    if !final_.is_dir() {
        return Err(RunError::Checkpoint { dir: final_, problem: "missing: the run has not finished training".into() });
    }
    let (resume, _) = crate::train::checkpoint::load(&final_, device)?;
    Ok((run, resume.sac))
}

#[cfg(test)]
mod tests {
    use super::quartiles;

    #[test]
    fn quartiles_interpolate_between_order_statistics() {
        // Sorted 1, 2, 3, 4, 5: the quartiles sit on the 2nd, 3rd and 4th values.
        assert_eq!(quartiles(&[5.0, 1.0, 4.0, 2.0, 3.0]), [2.0, 3.0, 4.0]);
        // Sorted 0, 10, 20, 30: positions 0.75, 1.5 and 2.25.
        assert_eq!(quartiles(&[30.0, 0.0, 20.0, 10.0]), [7.5, 15.0, 22.5]);
        assert_eq!(quartiles(&[0.4]), [0.4; 3]);
        assert!(quartiles(&[]).iter().all(|q| q.is_nan()));
    }
}
