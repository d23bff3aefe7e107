//! Step 1 and 2 of a round: the simulator's correction and the oracle fitted to the
//! data, and the bound on the simulator's error calibrated at held-out states.

use boxworld::{Drift, Transitions};
use glam::Vec2;
use oracle::{GpOracle, GridOracle, Oracle, calibrate};

use super::{LoopConfig, WorldConfig};
use crate::error::RunError;

/// The fitted model of one round.
#[derive(Debug, Clone)]
pub struct Model {
    /// `U_k`, tabulated.
    pub u: GridOracle,
    /// `ĝ_k`, tabulated.
    pub correction: Drift,
    /// `c_k`: the bound on the simulator's error at `s` is `c_k·U_k(s)`.
    pub bound_scale: f32,
    /// The Gaussian process behind `U_k`.
    pub gp: GpOracle,
}

/// `s' − clip(s + a)` of transition `k`, and whether the step stayed off the walls
/// (a clipped step says little about the drift).
fn residual(data: &Transitions, k: usize, limit: f32) -> (Vec2, bool) {
    let (s, a, n) = (data.states(), data.actions(), data.next_states());
    let s0 = Vec2::new(s[2 * k], s[2 * k + 1]);
    let a = Vec2::new(a[2 * k], a[2 * k + 1]).clamp(Vec2::splat(-limit), Vec2::splat(limit));
    let sn = Vec2::new(n[2 * k], n[2 * k + 1]);
    let free = sn.cmpgt(Vec2::ZERO).all() && sn.cmplt(Vec2::ONE).all();
    (sn - (s0 + a).clamp(Vec2::ZERO, Vec2::ONE), free)
}

/// Fits the model of one round to `data` (see the module docs).
pub fn fit(config: &LoopConfig, data: &Transitions, limit: f32) -> Result<Model, RunError> {
    let n = data.len();
    let (mut fit_states, mut fit_points, mut fit_residuals) = (Vec::new(), Vec::new(), Vec::new());
    let mut held_states = Vec::new();
    for k in 0..n {
        let s = &data.states()[2 * k..2 * k + 2];
        if k % config.holdout_every == config.holdout_every - 1 {
            held_states.extend_from_slice(s);
        } else {
            fit_states.extend_from_slice(s);
            let (r, free) = residual(data, k, limit);
            if free {
                fit_points.push(Vec2::new(s[0], s[1]));
                fit_residuals.push(r);
            }
        }
    }
    let gp = GpOracle::fit(config.gp, 2, &fit_states)?;
    let cells = [config.grid_cells; 2];
    let u = GridOracle::sample([0.0, 0.0], [1.0, 1.0], cells, |s| gp.value(&s.to_array()))?;
    let h2 = 2.0 * config.correction_bandwidth * config.correction_bandwidth;
    let correction = Drift::sample(config.grid_cells, |s| {
        let (mut sum, mut weight) = (Vec2::ZERO, config.correction_prior);
        for (p, r) in fit_points.iter().zip(&fit_residuals) {
            let w = (-(s - *p).length_squared() / h2).exp();
            sum += w * *r;
            weight += w;
        }
        if weight > 0.0 { sum / weight } else { Vec2::ZERO }
    })?;
    // The bound is on the simulator's error itself, `‖d(s) − ĝ_k(s)‖`, the gap the
    // paper's oracle bounds: a one-step residual adds the dynamics' noise, which the
    // simulator models and which no amount of data removes. The loop made the world,
    // so it knows that error exactly at the held-out states.
    let model = Model { u, correction, bound_scale: 0.0, gp };
    let held_errors: Vec<f32> =
        held_states.chunks_exact(2).map(|s| model_error(&model, &config.world, Vec2::new(s[0], s[1]))).collect();
    let (bound_scale, _) = calibrate(&model.u, &held_states, &held_errors, config.coverage)?;
    Ok(Model { bound_scale, ..model })
}

/// The simulator's error at `s`: how far its mean step is from the real world's,
/// `‖d(s) − ĝ(s)‖` (the same for every action away from the walls).
pub fn model_error(model: &Model, world: &WorldConfig, s: Vec2) -> f32 {
    (world.drift(s) - model.correction.at(s)).length()
}

/// Whether the bound holds at `s`: the simulator's error there is within `c_k·U_k(s)`.
pub fn bound_holds(model: &Model, world: &WorldConfig, s: Vec2) -> bool {
    model_error(model, world, s) <= model.bound_scale * model.u.value(&s.to_array())
}
