//! A learned oracle: the posterior standard deviation of a Gaussian process over
//! the states a dataset visited, on a bounded set of inducing points.
//!
//! With a squared-exponential kernel `k(x, y) = σ_f²·exp(−‖x − y‖²/(2ℓ²))` and
//! observation noise `σ_n`, a GP conditioned on the points `Z` has the posterior
//! variance
//!
//! ```text
//! var(s) = σ_f² − k_sᵀ (K + σ_n² I)⁻¹ k_s,    k_s = (k(s, z_i))_i,   K = (k(z_i, z_j))_ij
//! ```
//!
//! which depends only on where the data are, not on what was measured there: it
//! is high far from the data (`σ_f`) and low near it. `U(s) = √var(s)` is the
//! oracle, with the closed-form gradient
//! `∇U = −(Σ_i α_i ∇k(s, z_i))/U`, `α = (K + σ_n² I)⁻¹ k_s`, `∇k(s, z) = −k(s, z)(s − z)/ℓ²`.
//!
//! `Z` is chosen greedily from the data, in order: a state becomes an inducing
//! point when the GP on the points chosen so far still has a posterior variance
//! above `min_variance·σ_f²` there, until `max_inducing` points are chosen. So
//! each query costs `O(m²)` with `m ≤ max_inducing` however large the dataset
//! grows, and a dataset that extends another (the same states first) gives an
//! oracle that is nowhere higher. The Cholesky factor of `K + σ_n² I` is grown one
//! row per chosen point; the arithmetic is in `f64`.

use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::{Oracle, OracleError};

/// The largest inducing set a [`GpOracle`] may hold: queries keep their scratch
/// on the stack.
pub const MAX_INDUCING: usize = 512;

/// The largest state dimension a [`GpOracle`] takes (its gradient is accumulated
/// on the stack).
pub const MAX_DIM: usize = 8;

/// The hyperparameters of a [`GpOracle`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpConfig {
    /// Kernel length scale `ℓ` (in state units).
    pub length_scale: f32,
    /// Prior standard deviation `σ_f`: `U` far from every data point, and the
    /// oracle's [`Oracle::scale`].
    pub prior_std: f32,
    /// Observation noise `σ_n`: how far `U` drops at a data point.
    pub noise_std: f32,
    /// Most inducing points kept (at most [`MAX_INDUCING`]).
    pub max_inducing: usize,
    /// A state becomes an inducing point only where the posterior variance is
    /// still above this fraction of the prior's (in `(0, 1)`).
    pub min_variance: f32,
}

impl Default for GpConfig {
    fn default() -> Self {
        Self { length_scale: 0.08, prior_std: 1.0, noise_std: 0.05, max_inducing: 256, min_variance: 0.05 }
    }
}

impl GpConfig {
    fn validate(&self) -> Result<(), OracleError> {
        let positive = |name: &str, x: f32| {
            if x.is_finite() && x > 0.0 { Ok(()) } else { Err(OracleError::field(name, "a finite number > 0", x)) }
        };
        positive("length_scale", self.length_scale)?;
        positive("prior_std", self.prior_std)?;
        positive("noise_std", self.noise_std)?;
        if !(1..=MAX_INDUCING).contains(&self.max_inducing) {
            return Err(OracleError::field("max_inducing", format!("1 to {MAX_INDUCING}"), self.max_inducing));
        }
        if !(self.min_variance > 0.0 && self.min_variance < 1.0) {
            return Err(OracleError::field("min_variance", "a number in (0, 1)", self.min_variance));
        }
        Ok(())
    }
}

/// `U(s)`: the posterior standard deviation of a Gaussian process fitted to the
/// states of a dataset (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct GpOracle {
    config: GpConfig,
    d: usize,
    /// The inducing points, `m × d` row-major.
    z: Vec<f64>,
    /// The lower Cholesky factor of `K + σ_n² I`, `m × m` row-major.
    chol: Vec<f64>,
}

impl GpOracle {
    /// Fits the oracle to `states` (flat `N × d`, in the order they were visited).
    pub fn fit(config: GpConfig, d: usize, states: &[f32]) -> Result<Self, OracleError> {
        config.validate()?;
        if !(1..=MAX_DIM).contains(&d) {
            return Err(OracleError::field("d", format!("1 to {MAX_DIM}"), d));
        }
        let n = crate::batch_len(states, d)?;
        if let Some(i) = states.iter().position(|x| !x.is_finite()) {
            return Err(OracleError::field(format!("states[{i}]"), "a finite number", states[i]));
        }
        let mut gp = Self { config, d, z: Vec::new(), chol: Vec::new() };
        let threshold = f64::from(config.min_variance) * gp.prior_var();
        let mut row = [0.0_f64; MAX_INDUCING];
        for s in states.chunks_exact(d).take(n) {
            if gp.inducing() == config.max_inducing {
                break;
            }
            let m = gp.inducing();
            let var = gp.solve_lower(s, &mut row[..m]);
            if var > threshold {
                gp.push(s, &row[..m], var);
            }
        }
        Ok(gp)
    }

    /// Its hyperparameters.
    pub fn config(&self) -> &GpConfig {
        &self.config
    }

    /// Number of inducing points `m`.
    pub fn inducing(&self) -> usize {
        self.z.len() / self.d
    }

    /// Inducing point `i`.
    pub fn inducing_point(&self, i: usize) -> Vec<f32> {
        self.z[i * self.d..(i + 1) * self.d].iter().map(|&x| x as f32).collect()
    }

    fn prior_var(&self) -> f64 {
        f64::from(self.config.prior_std).powi(2)
    }

    /// `k(s, z_i)`.
    fn kernel(&self, s: &[f32], i: usize) -> f64 {
        let z = &self.z[i * self.d..(i + 1) * self.d];
        let r2: f64 = s.iter().zip(z).map(|(&a, &b)| (f64::from(a) - b).powi(2)).sum();
        let l = f64::from(self.config.length_scale);
        self.prior_var() * (-r2 / (2.0 * l * l)).exp()
    }

    /// Writes `v = L⁻¹ k_s` into `v` (length `m`) and returns the posterior
    /// variance `σ_f² − ‖v‖²` (clamped at 0 against rounding).
    fn solve_lower(&self, s: &[f32], v: &mut [f64]) -> f64 {
        let m = v.len();
        for i in 0..m {
            let row = &self.chol[i * m..i * m + i];
            let dot: f64 = row.iter().zip(&v[..i]).map(|(a, b)| a * b).sum();
            v[i] = (self.kernel(s, i) - dot) / self.chol[i * m + i];
        }
        (self.prior_var() - v.iter().map(|x| x * x).sum::<f64>()).max(0.0)
    }

    /// Adds `s` as an inducing point, given `v = L⁻¹ k_s` and its posterior
    /// variance: the new Cholesky row is `[vᵀ, √(var + σ_n²)]`.
    fn push(&mut self, s: &[f32], v: &[f64], var: f64) {
        let m = self.inducing();
        let mut chol = vec![0.0; (m + 1) * (m + 1)];
        for i in 0..m {
            chol[i * (m + 1)..i * (m + 1) + i + 1].copy_from_slice(&self.chol[i * m..i * m + i + 1]);
        }
        chol[m * (m + 1)..m * (m + 1) + m].copy_from_slice(v);
        chol[m * (m + 1) + m] = (var + f64::from(self.config.noise_std).powi(2)).sqrt();
        self.chol = chol;
        self.z.extend(s.iter().map(|&x| f64::from(x)));
    }

    /// `U(s)` and, if asked, `∇U(s)`.
    fn evaluate(&self, s: &[f32], grad: Option<&mut [f32]>) -> f32 {
        debug_assert_eq!(s.len(), self.d);
        let m = self.inducing();
        let mut v = [0.0_f64; MAX_INDUCING];
        let var = self.solve_lower(s, &mut v[..m]);
        // A floor far below any noise level keeps 1/U finite.
        let u = var.max(1e-24).sqrt();
        if let Some(grad) = grad {
            // α = L⁻ᵀ v, then ∇var = −2 Σ α_i ∇k_i and ∇U = ∇var / (2U).
            let mut alpha = [0.0_f64; MAX_INDUCING];
            for i in (0..m).rev() {
                let tail: f64 = ((i + 1)..m).map(|j| self.chol[j * m + i] * alpha[j]).sum();
                alpha[i] = (v[i] - tail) / self.chol[i * m + i];
            }
            let l2 = f64::from(self.config.length_scale).powi(2);
            grad.fill(0.0);
            let mut acc = [0.0_f64; MAX_DIM];
            let acc = &mut acc[..self.d];
            for (i, a) in alpha[..m].iter().enumerate() {
                // −2·α_i·∇k_i = 2·α_i·k_i·(s − z_i)/ℓ²
                let w = 2.0 * a * self.kernel(s, i) / l2;
                for (k, g) in acc.iter_mut().enumerate() {
                    *g += w * (f64::from(s[k]) - self.z[i * self.d + k]);
                }
            }
            for (g, a) in grad.iter_mut().zip(acc.iter()) {
                *g = (a / (2.0 * u)) as f32;
            }
        }
        u as f32
    }
}

impl Oracle for GpOracle {
    fn dim(&self) -> usize {
        self.d
    }

    fn value(&self, s: &[f32]) -> f32 {
        self.evaluate(s, None)
    }

    fn value_grad(&self, s: &[f32], grad: &mut [f32]) -> f32 {
        self.evaluate(s, Some(grad))
    }

    fn value_grad_2d(&self, s: Vec2) -> (f32, Vec2) {
        let mut g = [0.0_f32; 2];
        let u = self.evaluate(&s.to_array(), Some(&mut g));
        (u, Vec2::from_array(g))
    }

    fn scale(&self) -> f32 {
        self.config.prior_std
    }
}

/// A calibrated bound: the smallest scale `c` with `residual_i ≤ c·U(s_i)` for at
/// least a fraction `coverage` of the held-out pairs, where `residuals` are the
/// simulator's errors `‖s'_real − s'_sim‖` at `states` (flat `N × d`). Returns `c`
/// and the fraction of pairs the bound `c·U` holds on.
pub fn calibrate<O: Oracle + ?Sized>(
    oracle: &O,
    states: &[f32],
    residuals: &[f32],
    coverage: f32,
) -> Result<(f32, f32), OracleError> {
    let d = oracle.dim();
    let n = crate::batch_len(states, d)?;
    crate::check_len("residuals", residuals.len(), n)?;
    if n == 0 {
        return Err(OracleError::field("states", "at least one held-out transition", 0));
    }
    if !(coverage > 0.0 && coverage <= 1.0) {
        return Err(OracleError::field("coverage", "a fraction in (0, 1]", coverage));
    }
    if let Some(i) = residuals.iter().position(|r| !(r.is_finite() && *r >= 0.0)) {
        return Err(OracleError::field(format!("residuals[{i}]"), "a finite number >= 0", residuals[i]));
    }
    // The ratio each pair needs; a zero U needs an infinite scale unless its residual is zero.
    let mut ratios: Vec<f32> = states
        .chunks_exact(d)
        .zip(residuals)
        .map(|(s, &r)| {
            let u = oracle.value(s);
            if r == 0.0 {
                0.0
            } else if u > 0.0 {
                r / u
            } else {
                f32::INFINITY
            }
        })
        .collect();
    ratios.sort_by(f32::total_cmp);
    let k = ((coverage * n as f32).ceil() as usize).clamp(1, n);
    let c = ratios[k - 1];
    let held = ratios.iter().filter(|&&x| x <= c).count() as f32 / n as f32;
    Ok((c, held))
}
