//! A learned oracle on libtorch: an ensemble of small networks, each fitted to a
//! bootstrap resample of a dataset, that predict the correction the real dynamics
//! add to the nominal box-world step, `s' − clip(s + a)`, from the state. Where
//! the data are, the members agree; away from them they disagree, and their
//! disagreement is the oracle `U(s)` (with `∇U` by automatic differentiation).
//!
//! The box world reads an oracle millions of times per second without allocating,
//! so the ensemble is handed to it tabulated: [`Ensemble::to_grid`] samples `U` once
//! into an [`oracle::GridOracle`]. It lives here, not in `oracle`, so that
//! `oracle` never links libtorch.

use boxworld::Transitions;
use oracle::{GridOracle, OracleError};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use sac_flow::Adam;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// How an [`Ensemble`] is built and fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnsembleConfig {
    /// Number of members (at least 2: `U` is their disagreement).
    pub members: usize,
    /// Width of each member's two hidden layers.
    pub hidden: i64,
    /// Adam steps, each on one minibatch per member.
    pub updates: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// Seed of the initialisation and the resampling.
    pub seed: u64,
}

impl Default for EnsembleConfig {
    fn default() -> Self {
        Self { members: 5, hidden: 64, updates: 1500, batch_size: 256, lr: 1e-3, seed: 0 }
    }
}

fn invalid(field: &str, expected: &str, got: impl std::fmt::Display) -> OracleError {
    OracleError::InvalidField { field: field.into(), expected: expected.into(), got: got.to_string() }
}

/// The fitted ensemble.
#[derive(Debug)]
pub struct Ensemble {
    /// Holds every member's weights (members live under `m<k>`).
    _vs: nn::VarStore,
    members: Vec<nn::Sequential>,
}

fn member(p: &nn::Path<'_>, hidden: i64) -> nn::Sequential {
    nn::seq()
        .add(nn::linear(p / "l1", 2, hidden, Default::default()))
        .add_fn(|x| x.tanh())
        .add(nn::linear(p / "l2", hidden, hidden, Default::default()))
        .add_fn(|x| x.tanh())
        .add(nn::linear(p / "out", hidden, 2, Default::default()))
}

impl Ensemble {
    /// Fits the ensemble to `data` (2-D): member `k` sees a bootstrap resample.
    pub fn fit(config: EnsembleConfig, data: &Transitions) -> Result<Self, OracleError> {
        if config.members < 2 {
            return Err(invalid("members", "at least 2", config.members));
        }
        if config.hidden < 1 || config.updates == 0 || config.batch_size == 0 {
            return Err(invalid("hidden/updates/batch_size", "each at least 1", format!("{config:?}")));
        }
        if !(config.lr.is_finite() && config.lr > 0.0) {
            return Err(invalid("lr", "a finite number > 0", config.lr));
        }
        if data.dim() != 2 || data.is_empty() {
            return Err(invalid(
                "data",
                "a non-empty 2-D dataset",
                format!("{} transitions of dimension {}", data.len(), data.dim()),
            ));
        }
        tch::manual_seed(config.seed as i64);
        let vs = nn::VarStore::new(Device::Cpu);
        let members: Vec<_> =
            (0..config.members).map(|k| member(&(vs.root() / format!("m{k}")), config.hidden)).collect();
        let n = data.len();
        let x = Tensor::from_slice(data.states()).view([n as i64, 2]);
        let nominal: Vec<f32> =
            data.states().iter().zip(data.actions()).map(|(s, a)| (s + a).clamp(0.0, 1.0)).collect();
        let y = Tensor::from_slice(data.next_states()).view([n as i64, 2])
            - Tensor::from_slice(&nominal).view([n as i64, 2]);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(config.seed);
        // Each member's bootstrap resample, as row indices into the data.
        let resamples: Vec<Vec<i64>> =
            (0..config.members).map(|_| (0..n).map(|_| rng.random_range(0..n as i64)).collect()).collect();
        let mut adam = Adam::new(&vs, config.lr);
        for _ in 0..config.updates {
            let losses: Vec<Tensor> = members
                .iter()
                .zip(&resamples)
                .map(|(m, rows)| {
                    let pick: Vec<i64> = (0..config.batch_size).map(|_| rows[rng.random_range(0..n)]).collect();
                    let idx = Tensor::from_slice(&pick);
                    (m.forward(&x.index_select(0, &idx)) - y.index_select(0, &idx))
                        .square()
                        .sum_dim_intlist(1, false, Kind::Float)
                        .mean(Kind::Float)
                })
                .collect();
            adam.minimize(&Tensor::stack(&losses, 0).sum(Kind::Float), None);
        }
        Ok(Self { _vs: vs, members })
    }

    /// Every member's prediction at `states` (`[N, 2]`), as `[members, N, 2]`.
    fn predictions(&self, states: &Tensor) -> Tensor {
        Tensor::stack(&self.members.iter().map(|m| m.forward(states)).collect::<Vec<_>>(), 0)
    }

    /// `U` at `states` (`[N, 2]`) as a tensor `[N]`: the root mean squared
    /// distance of the members' predictions from their mean.
    fn disagreement(&self, states: &Tensor) -> Tensor {
        let preds = self.predictions(states);
        let mean = preds.mean_dim(0, true, Kind::Float);
        ((preds - mean).square().sum_dim_intlist(2, false, Kind::Float).mean_dim(0, false, Kind::Float) + 1e-12).sqrt()
    }

    /// `U(s)` and `∇U(s)` (flat `N × 2`) at `states` (flat `N × 2`), the gradient by
    /// automatic differentiation.
    pub fn value_grad(&self, states: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let n = states.len() as i64 / 2;
        let s = Tensor::from_slice(states).view([n, 2]).set_requires_grad(true);
        let u = self.disagreement(&s);
        u.sum(Kind::Float).backward();
        let grad = s.grad();
        (
            Vec::<f32>::try_from(u.detach()).expect("a float tensor"),
            Vec::<f32>::try_from(grad.view([-1])).expect("a float tensor"),
        )
    }

    /// The members' mean prediction of the correction `s' − clip(s + a)` at `states`.
    pub fn correction(&self, states: &[f32]) -> Vec<f32> {
        let n = states.len() as i64 / 2;
        tch::no_grad(|| {
            let s = Tensor::from_slice(states).view([n, 2]);
            Vec::<f32>::try_from(self.predictions(&s).mean_dim(0, false, Kind::Float).view([-1]))
                .expect("a float tensor")
        })
    }

    /// `U` tabulated on `cells × cells` cells of the unit square, for the box world.
    pub fn to_grid(&self, cells: usize) -> Result<GridOracle, OracleError> {
        let k = cells + 1;
        let points: Vec<f32> =
            (0..k).flat_map(|j| (0..k).flat_map(move |i| [i as f32 / cells as f32, j as f32 / cells as f32])).collect();
        let u = tch::no_grad(|| {
            let s = Tensor::from_slice(&points).view([(k * k) as i64, 2]);
            Vec::<f32>::try_from(self.disagreement(&s)).expect("a float tensor")
        });
        GridOracle::sample([0.0, 0.0], [1.0, 1.0], [cells, cells], |p| {
            let (i, j) = ((p.x * cells as f32).round() as usize, (p.y * cells as f32).round() as usize);
            u[j.min(cells) * k + i.min(cells)]
        })
    }
}
