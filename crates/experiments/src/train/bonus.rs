//! Exploration bonuses that depend on what the run has visited, added by the
//! driver to each training transition's reward before it enters the replay
//! buffer (so a transition keeps the bonus it was collected with, as in the
//! count-based exploration literature). Their state is part of the driver's and
//! of every checkpoint, so a resumed run goes on with the same counts.

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// A bonus on the reward, tagged by `kind` (`config.json`'s `bonus`, absent
/// for none).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BonusConfig {
    /// No bonus.
    #[default]
    None,
    /// The pseudo-count bonus `scale / √N(s′)` of count-based exploration
    /// (Strehl and Littman 2008; Bellemare et al. 2016 in its pseudo-count
    /// form), with `N(s′)` the visits so far, this one included, of the cell of
    /// a `cells × cells` grid over `[0, 1]²` that `s′` falls in.
    Count {
        /// Cells per axis.
        #[serde(default = "fifty")]
        cells: usize,
        /// The bonus of a first visit.
        #[serde(default = "one")]
        scale: f32,
    },
}

fn fifty() -> usize {
    50
}

fn one() -> f32 {
    1.0
}

/// The most cells per axis of the count grid.
pub const MAX_CELLS: usize = 1024;

impl BonusConfig {
    /// Whether this is no bonus (then `config.json` leaves `bonus` out).
    pub fn is_none(&self) -> bool {
        matches!(self, Self::None)
    }

    /// Checks every field, naming the one at fault.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self {
            Self::None => Ok(()),
            Self::Count { cells, scale } => {
                if !(2..=MAX_CELLS).contains(cells) {
                    return Err(ConfigError::new("bonus.cells", format!("at least 2 and at most {MAX_CELLS}"), cells));
                }
                if !(scale.is_finite() && *scale >= 0.0) {
                    return Err(ConfigError::new("bonus.scale", "a finite number ≥ 0", scale));
                }
                Ok(())
            }
        }
    }

    /// The empty state of this bonus for one run.
    pub fn state(&self) -> BonusState {
        match self {
            Self::None => BonusState::default(),
            Self::Count { cells, .. } => BonusState { visits: vec![0; cells * cells] },
        }
    }

    /// Adds the bonus of each next state of `next_obs` (`obs_dim` numbers each,
    /// the position first) to its reward, counting the visits in `state`, in
    /// order.
    pub fn add(&self, state: &mut BonusState, next_obs: &[f32], obs_dim: usize, rewards: &mut [f32]) {
        let Self::Count { cells, scale } = self else { return };
        for (r, s) in rewards.iter_mut().zip(next_obs.chunks_exact(obs_dim)) {
            let cell = |x: f32| ((x.clamp(0.0, 1.0) * *cells as f32) as usize).min(cells - 1);
            let v = &mut state.visits[cell(s[1]) * cells + cell(s[0])];
            *v += 1;
            *r += scale / (*v as f32).sqrt();
        }
    }
}

/// What a bonus remembers of a run: the visit counts of the count bonus
/// (empty for none).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BonusState {
    /// Visits per cell, row by row (`y` major).
    #[serde(default)]
    pub visits: Vec<u32>,
}

impl BonusState {
    /// Whether there is nothing to remember (no bonus).
    pub fn is_empty(&self) -> bool {
        self.visits.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_count_bonus_falls_as_one_over_the_root_of_the_visits_of_its_cell() {
        let bonus = BonusConfig::Count { cells: 4, scale: 0.5 };
        let mut state = bonus.state();
        // Three visits to the cell of (0.1, 0.1), one to (0.9, 0.6), in order.
        let next = [0.1, 0.1, 0.12, 0.2, 0.9, 0.6, 0.05, 0.24];
        let mut rewards = [1.0; 4];
        bonus.add(&mut state, &next, 2, &mut rewards);
        let expected = [1.0 + 0.5, 1.0 + 0.5 / 2f32.sqrt(), 1.0 + 0.5, 1.0 + 0.5 / 3f32.sqrt()];
        for (r, e) in rewards.iter().zip(expected) {
            assert!((r - e).abs() < 1e-6, "{rewards:?}");
        }
        assert_eq!(state.visits[0], 3);
        assert_eq!(state.visits[2 * 4 + 3], 1, "(0.9, 0.6) is in column 3, row 2");
        assert_eq!(state.visits.iter().sum::<u32>(), 4);
        // The box's edge belongs to the last cell; other observation entries are ignored.
        let mut r = [0.0];
        bonus.add(&mut state, &[1.0, 1.0, 0.7], 3, &mut r);
        assert_eq!(state.visits[15], 1);
        // No bonus changes nothing.
        let mut r = [2.0];
        BonusConfig::None.add(&mut BonusConfig::None.state(), &[0.5, 0.5], 2, &mut r);
        assert_eq!(r, [2.0]);
    }

    #[test]
    fn bad_fields_are_named() {
        let e = BonusConfig::Count { cells: 1, scale: 1.0 }.validate().unwrap_err().to_string();
        assert!(e.contains("bonus.cells"), "{e}");
        let e = BonusConfig::Count { cells: 10, scale: f32::NAN }.validate().unwrap_err().to_string();
        assert!(e.contains("bonus.scale"), "{e}");
        assert!(BonusConfig::None.validate().is_ok());
    }
}
