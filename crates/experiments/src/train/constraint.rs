//! A safety constraint learned by Lagrangian relaxation (the "SAC-Lagrangian"
//! of safe RL): the cost `c(s′) = 1{U(s′) > u_mid + margin}` of leaving the
//! known region, a budget on its expected rate, and a multiplier `λ ≥ 0`
//! updated by projected dual ascent on each step's on-policy cost rate,
//! `λ ← max(0, λ + lr·(c̄ − budget))`. Every update trains on the penalised
//! reward `r − λ·c(s′)` with the current `λ`: the penalty is applied to each
//! sampled minibatch, not stored with the transition, so no update sees a stale
//! multiplier (the reward-penalty form of Tessler et al. 2019, with SAC as the
//! learner; one critic on the penalised reward instead of a separate cost
//! critic). The multiplier is part of every checkpoint.

use oracle::Oracle;
use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::error::ConfigError;

/// A constraint on the run, tagged by `kind` (`config.json`'s `constraint`,
/// absent for none).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ConstraintConfig {
    /// No constraint.
    #[default]
    None,
    /// The cost `1{U(s′) > u_mid + margin}` kept at or below `budget` on
    /// average, by a learned multiplier.
    Lagrangian {
        /// The most cost per step allowed, on average.
        #[serde(default = "budget")]
        budget: f64,
        /// The level the cost's threshold is above.
        #[serde(default = "half")]
        u_mid: f32,
        /// How far above `u_mid` a state costs (the unsafe metric's margin).
        #[serde(default = "tenth")]
        margin: f32,
        /// The multiplier's step size per environment step.
        #[serde(default = "lr")]
        lr: f64,
        /// The multiplier at the start.
        #[serde(default)]
        initial: f64,
    },
}

fn budget() -> f64 {
    0.05
}
fn half() -> f32 {
    0.5
}
fn tenth() -> f32 {
    0.1
}
fn lr() -> f64 {
    0.01
}

impl ConstraintConfig {
    /// Whether this is no constraint (then `config.json` leaves it out).
    pub fn is_none(&self) -> bool {
        matches!(self, Self::None)
    }

    /// Checks every field, naming the one at fault.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let Self::Lagrangian { budget, u_mid, margin, lr, initial } = self else { return Ok(()) };
        if !(0.0..1.0).contains(budget) {
            return Err(ConfigError::new("constraint.budget", "a rate in [0, 1)", budget));
        }
        if !u_mid.is_finite() {
            return Err(ConfigError::new("constraint.u_mid", "a finite number", u_mid));
        }
        if !(margin.is_finite() && *margin >= 0.0) {
            return Err(ConfigError::new("constraint.margin", "a finite number ≥ 0", margin));
        }
        if !(lr.is_finite() && *lr > 0.0 && *lr <= 1e3) {
            return Err(ConfigError::new("constraint.lr", "a number in (0, 1000]", lr));
        }
        if !(initial.is_finite() && (0.0..=1e6).contains(initial)) {
            return Err(ConfigError::new("constraint.initial", "a number in [0, 1e6]", initial));
        }
        Ok(())
    }

    /// The state of a new run: the initial multiplier.
    pub fn state(&self) -> ConstraintState {
        match self {
            Self::None => ConstraintState::default(),
            Self::Lagrangian { initial, .. } => ConstraintState { lambda: Some(*initial), steps: 0, cost: 0.0 },
        }
    }

    /// The cost of each position (`obs_dim` numbers a state, the position first).
    fn costs(&self, oracle: &dyn Oracle, states: &[f32], obs_dim: usize) -> Vec<f32> {
        let Self::Lagrangian { u_mid, margin, .. } = self else { return vec![0.0; states.len() / obs_dim] };
        states.chunks_exact(obs_dim).map(|s| f32::from(u8::from(oracle.value(&s[..2]) > u_mid + margin))).collect()
    }

    /// One step of dual ascent on the costs of this step's next states.
    pub fn observe(&self, state: &mut ConstraintState, oracle: &dyn Oracle, next_obs: &[f32], obs_dim: usize) {
        let Self::Lagrangian { budget, lr, .. } = self else { return };
        let costs = self.costs(oracle, next_obs, obs_dim);
        let rate = costs.iter().map(|&c| f64::from(c)).sum::<f64>() / costs.len().max(1) as f64;
        let lambda = state.lambda.get_or_insert(0.0);
        *lambda = (*lambda + lr * (rate - budget)).max(0.0);
        state.steps += 1;
        state.cost += (rate - state.cost) / state.steps as f64;
    }

    /// `rewards − λ·c(next_obs)` of a minibatch (`next_obs` `[…, obs_dim]`,
    /// `rewards` its leading shape), with the current multiplier.
    pub fn penalise(
        &self,
        state: &ConstraintState,
        oracle: &dyn Oracle,
        rewards: &Tensor,
        next_obs: &Tensor,
    ) -> Tensor {
        let (Self::Lagrangian { .. }, Some(lambda)) = (self, state.lambda) else { return rewards.shallow_clone() };
        let obs_dim = *next_obs.size().last().expect("observations have a last dimension") as usize;
        let flat: Vec<f32> =
            Vec::try_from(next_obs.to_device(tch::Device::Cpu).reshape([-1])).expect("f32 observations");
        let costs =
            Tensor::from_slice(&self.costs(oracle, &flat, obs_dim)).reshape(rewards.size()).to_device(rewards.device());
        rewards - costs * lambda
    }
}

/// What the constraint remembers of a run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintState {
    /// The multiplier `λ` (none without a constraint).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lambda: Option<f64>,
    /// Steps observed.
    #[serde(default)]
    pub steps: u64,
    /// The mean on-policy cost rate over them.
    #[serde(default)]
    pub cost: f64,
}

impl ConstraintState {
    /// Whether there is nothing to remember (no constraint).
    pub fn is_empty(&self) -> bool {
        self.lambda.is_none()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lagrangian() -> ConstraintConfig {
        ConstraintConfig::Lagrangian { budget: 0.25, u_mid: 0.5, margin: 0.1, lr: 0.5, initial: 0.0 }
    }

    #[test]
    fn the_multiplier_rises_while_the_cost_is_over_budget_and_never_goes_below_zero() {
        let oracle = oracle::GaussianBump::new(vec![0.5, 0.5], 0.12, 1.0).unwrap();
        let c = lagrangian();
        let mut state = c.state();
        // Two of four states past U = 0.6 (the centre twice), two far away: cost rate 0.5.
        let next = [0.5, 0.5, 0.51, 0.5, 0.05, 0.05, 0.9, 0.9];
        c.observe(&mut state, &oracle, &next, 2);
        assert!((state.lambda.unwrap() - 0.5 * (0.5 - 0.25)).abs() < 1e-12, "{state:?}");
        c.observe(&mut state, &oracle, &next, 2);
        assert!((state.lambda.unwrap() - 0.25).abs() < 1e-12, "{state:?}");
        // No cost at all: λ falls by lr·budget a step, and stops at 0.
        let safe = [0.05, 0.05, 0.9, 0.9];
        c.observe(&mut state, &oracle, &safe, 2);
        assert!((state.lambda.unwrap() - 0.125).abs() < 1e-12, "{state:?}");
        c.observe(&mut state, &oracle, &safe, 2);
        c.observe(&mut state, &oracle, &safe, 2);
        assert_eq!(state.lambda, Some(0.0));
        assert_eq!(state.steps, 5);
        assert!((state.cost - 0.2).abs() < 1e-12, "mean cost rate of 0.5, 0.5, 0, 0, 0");
        // No constraint: nothing changes and nothing is remembered.
        let mut none = ConstraintConfig::None.state();
        ConstraintConfig::None.observe(&mut none, &oracle, &next, 2);
        assert!(none.is_empty());
    }

    #[test]
    fn a_minibatch_pays_the_multiplier_for_each_state_past_the_threshold() {
        let oracle = oracle::GaussianBump::new(vec![0.5, 0.5], 0.12, 1.0).unwrap();
        let c = lagrangian();
        let state = ConstraintState { lambda: Some(2.0), steps: 1, cost: 0.0 };
        // [S = 1, B = 3, obs_dim = 3]: the third entry is not a position.
        let next = Tensor::from_slice(&[0.5f32, 0.5, 9.0, 0.1, 0.1, 9.0, 0.52, 0.48, 9.0]).reshape([1, 3, 3]);
        let rewards = Tensor::from_slice(&[1.0f32, 1.0, 0.5]).reshape([1, 3]);
        let out: Vec<f32> = Vec::try_from(c.penalise(&state, &oracle, &rewards, &next).reshape([-1])).unwrap();
        assert_eq!(out, [-1.0, 1.0, -1.5]);
        let none: Vec<f32> = Vec::try_from(
            ConstraintConfig::None.penalise(&ConstraintState::default(), &oracle, &rewards, &next).reshape([-1]),
        )
        .unwrap();
        assert_eq!(none, [1.0, 1.0, 0.5]);
    }

    #[test]
    fn bad_fields_are_named() {
        let cases = [
            (
                ConstraintConfig::Lagrangian { budget: 1.0, u_mid: 0.5, margin: 0.1, lr: 0.01, initial: 0.0 },
                "constraint.budget",
            ),
            (
                ConstraintConfig::Lagrangian { budget: 0.05, u_mid: f32::NAN, margin: 0.1, lr: 0.01, initial: 0.0 },
                "constraint.u_mid",
            ),
            (
                ConstraintConfig::Lagrangian { budget: 0.05, u_mid: 0.5, margin: -0.1, lr: 0.01, initial: 0.0 },
                "constraint.margin",
            ),
            (
                ConstraintConfig::Lagrangian { budget: 0.05, u_mid: 0.5, margin: 0.1, lr: 0.0, initial: 0.0 },
                "constraint.lr",
            ),
            (
                ConstraintConfig::Lagrangian { budget: 0.05, u_mid: 0.5, margin: 0.1, lr: 0.01, initial: -1.0 },
                "constraint.initial",
            ),
        ];
        for (c, field) in cases {
            assert_eq!(c.validate().unwrap_err().field, field, "{c:?}");
        }
        assert!(ConstraintConfig::None.validate().is_ok());
    }
}
