//! Exploration bonuses that depend on what the run has visited, added by the
//! driver to each training transition's reward before it enters the replay
//! buffer (so a transition keeps the bonus it was collected with, as in the
//! count-based exploration literature). Their state is part of the driver's and
//! of every checkpoint, so a resumed run goes on where it stopped.
//!
//! Each is the standard bonus of its paper on the box world's position `s′`
//! (the first `d` observation entries: two on the plane; the grid bonuses,
//! counts and SMM, work in any dimension), with that paper's hyperparameters
//! where it gives them; where this setting differs from the paper's, the
//! variant says how.

mod apt;
mod count;
mod rnd;
mod smm;

use oracle::Oracle;
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

pub use apt::AptState;
pub use rnd::{Mlp, RndState};
pub use smm::SmmState;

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
    /// a grid of `cells` per axis over `[0, 1]^d` that `s′` falls in.
    Count {
        /// Cells per axis.
        #[serde(default = "fifty")]
        cells: usize,
        /// The bonus of a first visit.
        #[serde(default = "one")]
        scale: f32,
    },
    /// Random network distillation (Burda et al. 2019): a fixed, randomly
    /// initialised target network `f` and a predictor `f̂` trained online to
    /// match it on the states visited; the bonus is `scale · e(s′) / σ`, with
    /// `e` the mean squared difference of `f̂(s′)` and `f(s′)` over their
    /// outputs and `σ` the running standard deviation of `e` over every state
    /// so far. Both networks are
    /// `2 → hidden → hidden → features` ReLU MLPs on the position mapped to zero
    /// mean and unit variance over the box (`(s − ½)·√12`, clipped to `±5` as
    /// the paper clips its normalised observations); the predictor takes one
    /// Adam step (the paper's learning rate) on each step's batch of next
    /// states, after their bonus is computed. The paper normalises by the
    /// standard deviation of the discounted intrinsic return; the error's own
    /// is used here, which keeps a transition's bonus independent of the
    /// episode it is in.
    Rnd {
        /// The bonus's weight.
        #[serde(default = "one")]
        scale: f32,
        /// Width of both networks' hidden layers.
        #[serde(default = "sixty_four")]
        hidden: usize,
        /// Width of their output (the features matched).
        #[serde(default = "sixteen")]
        features: usize,
        /// The predictor's Adam learning rate.
        #[serde(default = "rnd_lr")]
        lr: f32,
    },
    /// State marginal matching (Lee et al. 2019) with one skill: the reward
    /// `scale · (log p*(s′) − log q(s′))`, with both densities on a
    /// histogram of `cells` per axis over `[0, 1]^d`. `q` is the density of the
    /// agent's last `window` states (Laplace-smoothed: one pseudo-visit per
    /// cell); the target `p*` is uniform over the band `|U − u_mid| ≤ epsilon`
    /// (the cells whose centre is in it), mixed with a uniform density over the
    /// whole box of weight `floor` so that its logarithm is finite outside the
    /// band. The paper fits `q` with a variational autoencoder on high-
    /// dimensional states; a histogram is the exact density estimate of a
    /// low-dimensional state. Its historical averaging of policies is not used:
    /// a deployment here is one frozen policy, the thing measured.
    Smm {
        /// The reward's weight.
        #[serde(default = "one")]
        scale: f32,
        /// Cells per axis of the histogram.
        #[serde(default = "fifty")]
        cells: usize,
        /// How many recent states make `q`.
        #[serde(default = "ten_thousand")]
        window: usize,
        /// The level of the target band's centre.
        #[serde(default = "half")]
        u_mid: f32,
        /// The target band's half-width in `U`.
        #[serde(default = "tenth")]
        epsilon: f32,
        /// The weight of the uniform part of `p*`, in `(0, 1)`.
        #[serde(default = "hundredth")]
        floor: f32,
    },
    /// Active pre-training's particle-based entropy bonus (Liu and Abbeel
    /// 2021): `scale · log(1 + d̄(s′)/m)`, with `d̄(s′)` the mean distance from
    /// `s′` to its `k` nearest neighbours among the last `particles` states
    /// visited (this step's others included) and `m` the running mean of `d̄`
    /// (the paper's normalisation). The paper computes it on each sampled
    /// minibatch at update time; here a transition's bonus is fixed when it is
    /// collected, like every other bonus, against a set of recent states the
    /// size of a minibatch.
    Apt {
        /// The bonus's weight.
        #[serde(default = "one")]
        scale: f32,
        /// Neighbours averaged (the paper's 12).
        #[serde(default = "twelve")]
        k: usize,
        /// Recent states the neighbours are drawn from.
        #[serde(default = "particles")]
        particles: usize,
    },
}

fn fifty() -> usize {
    50
}
fn one() -> f32 {
    1.0
}
fn sixty_four() -> usize {
    64
}
fn sixteen() -> usize {
    16
}
fn rnd_lr() -> f32 {
    1e-4
}
fn ten_thousand() -> usize {
    10_000
}
fn half() -> f32 {
    0.5
}
fn tenth() -> f32 {
    0.1
}
fn hundredth() -> f32 {
    0.01
}
fn twelve() -> usize {
    12
}
fn particles() -> usize {
    1024
}

/// The most cells per axis of a histogram or count grid.
pub const MAX_CELLS: usize = 1024;
/// The most cells of a histogram or count grid in all (`cells^d`): 64 MiB of
/// counts.
pub const MAX_GRID_CELLS: usize = 1 << 24;
/// The widest RND network layer: the networks run in plain Rust on the
/// driver's thread and are checkpointed as numbers (at 256, about half a
/// million of them with the optimiser's moments).
pub const MAX_WIDTH: usize = 256;
/// The most recent states SMM's window or APT's particles may hold.
pub const MAX_WINDOW: usize = 1 << 20;
/// The most particles APT may hold (each new state is compared with all).
pub const MAX_PARTICLES: usize = 1 << 14;

impl BonusConfig {
    /// Whether this is no bonus (then `config.json` leaves `bonus` out).
    pub fn is_none(&self) -> bool {
        matches!(self, Self::None)
    }

    /// Checks every field, naming the one at fault.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let scale = match self {
            Self::None => return Ok(()),
            Self::Count { cells, scale } => {
                in_range("bonus.cells", *cells, 2, MAX_CELLS)?;
                scale
            }
            Self::Rnd { scale, hidden, features, lr } => {
                in_range("bonus.hidden", *hidden, 1, MAX_WIDTH)?;
                in_range("bonus.features", *features, 1, MAX_WIDTH)?;
                if !(lr.is_finite() && *lr > 0.0 && *lr <= 1.0) {
                    return Err(ConfigError::new("bonus.lr", "a number in (0, 1]", lr));
                }
                scale
            }
            Self::Smm { scale, cells, window, u_mid, epsilon, floor } => {
                in_range("bonus.cells", *cells, 2, MAX_CELLS)?;
                in_range("bonus.window", *window, 1, MAX_WINDOW)?;
                if !u_mid.is_finite() {
                    return Err(ConfigError::new("bonus.u_mid", "a finite number", u_mid));
                }
                if !(epsilon.is_finite() && *epsilon > 0.0) {
                    return Err(ConfigError::new("bonus.epsilon", "a finite number > 0", epsilon));
                }
                if !(*floor > 0.0 && *floor < 1.0) {
                    return Err(ConfigError::new("bonus.floor", "a number in (0, 1)", floor));
                }
                scale
            }
            Self::Apt { scale, k, particles } => {
                in_range("bonus.particles", *particles, 2, MAX_PARTICLES)?;
                in_range("bonus.k", *k, 1, particles - 1)?;
                scale
            }
        };
        if !(scale.is_finite() && *scale >= 0.0) {
            return Err(ConfigError::new("bonus.scale", "a finite number ≥ 0", scale));
        }
        Ok(())
    }

    /// Checks the bonus for the oracle's dimension `d` and builds what it
    /// needs of the oracle (SMM's target band). RND and APT are refused beyond
    /// the plane (their networks and distances take a 2-D position), naming
    /// `bonus.kind`; a grid of more than [`MAX_GRID_CELLS`] cells names
    /// `bonus.cells`; an SMM band that no cell's centre lies in names
    /// `bonus.u_mid`.
    pub fn build(&self, oracle: &dyn Oracle) -> Result<Bonus, ConfigError> {
        self.validate()?;
        let dim = oracle.dim();
        match self {
            Self::Rnd { .. } | Self::Apt { .. } if dim != 2 => {
                return Err(ConfigError::new("bonus.kind", "none, count or smm in a world of env.dim ≠ 2", dim));
            }
            Self::Count { cells, .. } | Self::Smm { cells, .. } => {
                let total = u32::try_from(dim).ok().and_then(|d| cells.checked_pow(d));
                if total.is_none_or(|t| t > MAX_GRID_CELLS) {
                    return Err(ConfigError::new(
                        "bonus.cells",
                        format!("at most {MAX_GRID_CELLS} cells in all (cells^{dim})"),
                        cells,
                    ));
                }
            }
            _ => {}
        }
        let band = match self {
            Self::Smm { cells, u_mid, epsilon, .. } => {
                let band = smm::band(oracle, *cells, dim, *u_mid, *epsilon);
                if !band.iter().any(|&b| b) {
                    return Err(ConfigError {
                        field: "bonus.u_mid".into(),
                        problem: format!(
                            "no cell of the histogram ({cells} per axis) has its centre in the band |U − {u_mid}| \
                             ≤ {epsilon}; choose a level the oracle takes, or a wider bonus.epsilon"
                        ),
                    });
                }
                band
            }
            _ => Vec::new(),
        };
        Ok(Bonus { config: self.clone(), dim, band })
    }
}

fn in_range(field: &str, value: usize, low: usize, high: usize) -> Result<(), ConfigError> {
    if (low..=high).contains(&value) {
        Ok(())
    } else {
        Err(ConfigError::new(field, format!("at least {low} and at most {high}"), value))
    }
}

/// A checked bonus with what it needs of the oracle: what the driver calls.
#[derive(Debug, Clone, PartialEq)]
pub struct Bonus {
    config: BonusConfig,
    /// The position's dimension `d`.
    dim: usize,
    /// SMM: whether each histogram cell ([`cell_of`]'s order) is in the band.
    band: Vec<bool>,
}

impl Bonus {
    /// Its config.
    pub fn config(&self) -> &BonusConfig {
        &self.config
    }

    /// The empty state of this bonus for one run; `seed` draws RND's networks.
    pub fn state(&self, seed: u64) -> BonusState {
        let mut state = BonusState::default();
        match self.config {
            BonusConfig::None => {}
            BonusConfig::Count { cells, .. } => state.visits = vec![0; cells.pow(self.dim as u32)],
            BonusConfig::Rnd { hidden, features, .. } => state.rnd = Some(RndState::new(hidden, features, seed)),
            BonusConfig::Smm { .. } => state.smm = Some(SmmState::default()),
            BonusConfig::Apt { .. } => state.apt = Some(AptState::default()),
        }
        state
    }

    /// Adds the bonus of each next state of `next_obs` (`obs_dim` numbers each,
    /// the position first) to its reward, updating `state` with them, in order.
    ///
    /// # Panics
    ///
    /// If `state` is not a state of this bonus.
    pub fn add(&self, state: &mut BonusState, next_obs: &[f32], obs_dim: usize, rewards: &mut [f32]) {
        const MISMATCH: &str = "a bonus state of the bonus's own kind";
        let d = self.dim;
        // The grid cell of each position, for the count and SMM bonuses.
        let cells_of =
            |cells: usize| -> Vec<usize> { next_obs.chunks_exact(obs_dim).map(|s| cell_of(&s[..d], cells)).collect() };
        let positions = || -> Vec<[f32; 2]> { next_obs.chunks_exact(obs_dim).map(|s| [s[0], s[1]]).collect() };
        debug_assert_eq!(next_obs.len() / obs_dim, rewards.len());
        match self.config {
            BonusConfig::None => {}
            BonusConfig::Count { cells, scale } => count::add(scale, &mut state.visits, &cells_of(cells), rewards),
            BonusConfig::Rnd { scale, lr, .. } => {
                state.rnd.as_mut().expect(MISMATCH).add(scale, lr, &positions(), rewards);
            }
            BonusConfig::Smm { scale, cells, window, floor, .. } => {
                let cells = cells_of(cells);
                state.smm.as_mut().expect(MISMATCH).add(scale, window, floor, &self.band, &cells, rewards);
            }
            BonusConfig::Apt { scale, k, particles } => {
                state.apt.as_mut().expect(MISMATCH).add(scale, k, particles, &positions(), rewards);
            }
        }
    }
}

/// What a bonus remembers of a run (nothing for none): the part of its kind.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BonusState {
    /// The count bonus: visits per cell (the first coordinate's cell varying
    /// fastest: in 2-D row by row, `y` major).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub visits: Vec<u32>,
    /// RND's networks, the predictor's optimiser and the error's statistics.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rnd: Option<RndState>,
    /// SMM's window of recent states.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smm: Option<SmmState>,
    /// APT's particles and running mean.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub apt: Option<AptState>,
}

impl BonusState {
    /// Whether there is nothing to remember (no bonus).
    pub fn is_empty(&self) -> bool {
        self.visits.is_empty() && self.rnd.is_none() && self.smm.is_none() && self.apt.is_none()
    }
}

/// The histogram cell of `x ∈ [0, 1]` on `cells` per axis (the box's far edge
/// in the last one).
fn cell(x: f32, cells: usize) -> usize {
    ((x.clamp(0.0, 1.0) * cells as f32) as usize).min(cells - 1)
}

/// The cell index of position `p` on `cells` per axis: the first coordinate's
/// cell varies fastest (in 2-D, row by row, `y` major).
fn cell_of(p: &[f32], cells: usize) -> usize {
    p.iter().rev().fold(0, |index, &x| index * cells + cell(x, cells))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_fields_are_named() {
        let cases = [
            (BonusConfig::Count { cells: 1, scale: 1.0 }, "bonus.cells"),
            (BonusConfig::Count { cells: 10, scale: f32::NAN }, "bonus.scale"),
            (BonusConfig::Rnd { scale: 1.0, hidden: 0, features: 4, lr: 1e-3 }, "bonus.hidden"),
            (BonusConfig::Rnd { scale: 1.0, hidden: 4, features: 0, lr: 1e-3 }, "bonus.features"),
            (BonusConfig::Rnd { scale: 1.0, hidden: 4, features: 4, lr: 0.0 }, "bonus.lr"),
            (BonusConfig::Rnd { scale: -1.0, hidden: 4, features: 4, lr: 1e-3 }, "bonus.scale"),
            (
                BonusConfig::Smm { scale: 1.0, cells: 10, window: 0, u_mid: 0.5, epsilon: 0.1, floor: 0.01 },
                "bonus.window",
            ),
            (
                BonusConfig::Smm { scale: 1.0, cells: 10, window: 5, u_mid: 0.5, epsilon: 0.0, floor: 0.01 },
                "bonus.epsilon",
            ),
            (
                BonusConfig::Smm { scale: 1.0, cells: 10, window: 5, u_mid: f32::INFINITY, epsilon: 0.1, floor: 0.01 },
                "bonus.u_mid",
            ),
            (
                BonusConfig::Smm { scale: 1.0, cells: 10, window: 5, u_mid: 0.5, epsilon: 0.1, floor: 1.0 },
                "bonus.floor",
            ),
            (BonusConfig::Apt { scale: 1.0, k: 12, particles: 12 }, "bonus.k"),
            (BonusConfig::Apt { scale: 1.0, k: 0, particles: 12 }, "bonus.k"),
            (BonusConfig::Apt { scale: 1.0, k: 1, particles: 1 }, "bonus.particles"),
        ];
        for (config, field) in cases {
            let e = config.validate().unwrap_err();
            assert_eq!(e.field, field, "{config:?}: {e}");
        }
        assert!(BonusConfig::None.validate().is_ok());
    }

    #[test]
    fn an_smm_band_the_oracle_never_reaches_is_refused_naming_u_mid() {
        let oracle = oracle::GaussianBump::new(vec![0.5, 0.5], 0.12, 1.0).unwrap();
        let smm = |u_mid| BonusConfig::Smm { scale: 1.0, cells: 20, window: 10, u_mid, epsilon: 0.05, floor: 0.01 };
        let e = smm(1.5).build(&oracle).unwrap_err();
        assert_eq!(e.field, "bonus.u_mid", "{e}");
        assert!(smm(0.5).build(&oracle).is_ok());
    }

    #[test]
    fn a_state_is_empty_only_for_no_bonus() {
        let oracle = oracle::GaussianBump::new(vec![0.5, 0.5], 0.12, 1.0).unwrap();
        assert!(BonusConfig::None.build(&oracle).unwrap().state(0).is_empty());
        let kinds = [
            BonusConfig::Count { cells: 4, scale: 1.0 },
            BonusConfig::Rnd { scale: 1.0, hidden: 4, features: 2, lr: 1e-3 },
            BonusConfig::Smm { scale: 1.0, cells: 20, window: 10, u_mid: 0.5, epsilon: 0.05, floor: 0.01 },
            BonusConfig::Apt { scale: 1.0, k: 2, particles: 8 },
        ];
        for kind in kinds {
            let bonus = kind.build(&oracle).unwrap();
            let mut state = bonus.state(3);
            assert!(!state.is_empty(), "{kind:?}");
            let mut r = [0.0; 3];
            bonus.add(&mut state, &[0.1, 0.2, 0.3, 0.4, 0.5, 0.6], 2, &mut r);
            let json = serde_json::to_string(&state).unwrap();
            let back: BonusState = serde_json::from_str(&json).unwrap();
            assert_eq!(back, state, "{kind:?}: a checkpointed state reads back the same");
        }
    }

    #[test]
    fn the_grid_bonuses_work_beyond_the_plane_and_the_others_are_refused_by_name() {
        let oracle = oracle::GaussianBump::new(vec![0.5; 3], 0.12, 1.0).unwrap();
        // The cell index: the first coordinate fastest, so the 2-D order is kept.
        assert_eq!(cell_of(&[0.9, 0.1], 4), 3);
        assert_eq!(cell_of(&[0.1, 0.9], 4), 3 * 4);
        assert_eq!(cell_of(&[0.1, 0.3, 0.9], 4), 4 + 3 * 16);
        let count = BonusConfig::Count { cells: 4, scale: 1.0 }.build(&oracle).unwrap();
        let mut state = count.state(0);
        assert_eq!(state.visits.len(), 64);
        // Two 3-D positions (with a fourth observation entry each) in one cell, one elsewhere.
        let mut r = [0.0; 3];
        count.add(&mut state, &[0.1, 0.3, 0.9, 7.0, 0.12, 0.26, 0.8, 7.0, 0.1, 0.3, 0.1, 7.0], 4, &mut r);
        assert_eq!(r, [1.0, 1.0 / 2f32.sqrt(), 1.0]);
        assert_eq!((state.visits[4 + 3 * 16], state.visits[4]), (2, 1));
        // SMM's band is the shell |U − ½| ≤ ε around the level sphere, on cells^3 cells.
        let smm = BonusConfig::Smm { scale: 1.0, cells: 20, window: 100, u_mid: 0.5, epsilon: 0.1, floor: 0.01 };
        let bonus = smm.build(&oracle).unwrap();
        assert_eq!(bonus.band.len(), 8000);
        let radius = |c: usize| {
            let x = [c % 20, c / 20 % 20, c / 400].map(|i| (i as f32 + 0.5) / 20.0 - 0.5);
            x.iter().map(|v| v * v).sum::<f32>().sqrt()
        };
        let in_band: Vec<f32> = (0..8000).filter(|&c| bonus.band[c]).map(radius).collect();
        assert!(!in_band.is_empty());
        // U = ½ at r = 0.141; |U − ½| ≤ 0.1 between r = 0.121 and 0.160.
        assert!(in_band.iter().all(|&r| (0.118..0.163).contains(&r)), "{in_band:?}");
        let mut state = bonus.state(0);
        let (mut on, mut off) = ([0.0], [0.0]);
        bonus.add(&mut state, &[0.5 + 0.141, 0.5, 0.5], 3, &mut on);
        bonus.add(&mut state, &[0.05, 0.05, 0.05], 3, &mut off);
        assert!(on[0] > off[0], "on the shell {on:?}, in a corner {off:?}");
        for kind in [
            BonusConfig::Rnd { scale: 1.0, hidden: 4, features: 2, lr: 1e-3 },
            BonusConfig::Apt { scale: 1.0, k: 2, particles: 8 },
        ] {
            assert_eq!(kind.build(&oracle).unwrap_err().field, "bonus.kind", "{kind:?}");
        }
        let e = BonusConfig::Count { cells: 1024, scale: 1.0 }.build(&oracle).unwrap_err();
        assert_eq!(e.field, "bonus.cells", "{e}");
    }
}
