//! Random network distillation: the error of a predictor trained to match a
//! fixed random network, normalised by its running standard deviation.

use rand::{Rng, RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

/// A ReLU multilayer perceptron with a linear output, small enough to run in
/// plain Rust on the driver's thread (so that the bonus is the same on any
/// thread count and is checkpointed as plain numbers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mlp {
    /// The widths: input, hidden layers, output.
    pub sizes: Vec<usize>,
    /// Each layer's weights (`out × in`, row by row) then its biases.
    pub params: Vec<f32>,
}

impl Mlp {
    /// Weights and biases drawn uniformly from `±1/√fan_in` (the default of
    /// common deep-learning libraries' linear layers).
    pub fn random(sizes: &[usize], rng: &mut impl Rng) -> Self {
        let mut params = Vec::new();
        for w in sizes.windows(2) {
            let bound = 1.0 / (w[0] as f32).sqrt();
            params.extend((0..w[0] * w[1] + w[1]).map(|_| rng.random_range(-bound..=bound)));
        }
        Self { sizes: sizes.to_vec(), params }
    }

    /// The output at `x`, with every layer's activations (inputs first) when
    /// `keep` is given.
    pub fn forward(&self, x: &[f32], mut keep: Option<&mut Vec<Vec<f32>>>) -> Vec<f32> {
        let mut a = x.to_vec();
        let mut at = 0;
        let layers = self.sizes.len() - 1;
        for (l, w) in self.sizes.windows(2).enumerate() {
            let (n_in, n_out) = (w[0], w[1]);
            let (weights, biases) = self.params[at..at + n_in * n_out + n_out].split_at(n_in * n_out);
            at += n_in * n_out + n_out;
            let mut z: Vec<f32> = weights.chunks_exact(n_in).zip(biases).map(|(row, b)| b + dot(row, &a)).collect();
            if l + 1 < layers {
                z.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            if let Some(keep) = keep.as_deref_mut() {
                keep.push(std::mem::replace(&mut a, z));
            } else {
                a = z;
            }
        }
        a
    }

    /// Adds to `grad` the gradient of `g · output` with respect to the
    /// parameters, given the activations `forward` kept (`g` the gradient of
    /// the loss with respect to the output).
    fn backward(&self, activations: &[Vec<f32>], g: &[f32], grad: &mut [f32]) {
        let mut offsets = Vec::new();
        let mut at = 0;
        for w in self.sizes.windows(2) {
            offsets.push(at);
            at += w[0] * w[1] + w[1];
        }
        let mut delta = g.to_vec();
        for l in (0..self.sizes.len() - 1).rev() {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let input = &activations[l];
            let at = offsets[l];
            for (o, &d) in delta.iter().enumerate() {
                let row = &mut grad[at + o * n_in..at + (o + 1) * n_in];
                row.iter_mut().zip(input).for_each(|(g, &x)| *g += d * x);
                grad[at + n_in * n_out + o] += d;
            }
            if l > 0 {
                let weights = &self.params[at..at + n_in * n_out];
                let mut previous = vec![0.0; n_in];
                for (row, &d) in weights.chunks_exact(n_in).zip(&delta) {
                    previous.iter_mut().zip(row).for_each(|(p, &w)| *p += w * d);
                }
                // The input of layer l is the ReLU of layer l − 1: no gradient where it is 0.
                previous.iter_mut().zip(input).for_each(|(p, &x)| {
                    if x <= 0.0 {
                        *p = 0.0;
                    }
                });
                delta = previous;
            }
        }
    }
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The position `s ∈ [0, 1]²` with zero mean and unit variance over the box,
/// clipped to `±5`.
fn normalise(p: [f32; 2]) -> [f32; 2] {
    let scale = 12f32.sqrt();
    p.map(|x| ((x - 0.5) * scale).clamp(-5.0, 5.0))
}

/// RND's memory: both networks, the predictor's Adam moments, and the
/// running mean and variance of the prediction error (Welford).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RndState {
    /// The fixed random network.
    pub target: Mlp,
    /// The network trained to match it.
    pub predictor: Mlp,
    /// Adam's first moments of the predictor's parameters.
    pub m: Vec<f32>,
    /// Adam's second moments.
    pub v: Vec<f32>,
    /// Adam steps taken.
    pub steps: u64,
    /// Errors seen.
    pub seen: u64,
    /// Their mean.
    pub mean: f64,
    /// Their sum of squared deviations from the mean.
    pub m2: f64,
}

impl RndState {
    pub(super) fn new(hidden: usize, features: usize, seed: u64) -> Self {
        let sizes = [2, hidden, hidden, features];
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let target = Mlp::random(&sizes, &mut rng);
        let predictor = Mlp::random(&sizes, &mut rng);
        let n = predictor.params.len();
        Self { target, predictor, m: vec![0.0; n], v: vec![0.0; n], steps: 0, seen: 0, mean: 0.0, m2: 0.0 }
    }

    /// The prediction error `‖f̂(x) − f(x)‖²/features` at each position.
    pub fn errors(&self, positions: &[[f32; 2]]) -> Vec<f32> {
        positions
            .iter()
            .map(|&p| {
                let x = normalise(p);
                let (y, t) = (self.predictor.forward(&x, None), self.target.forward(&x, None));
                y.iter().zip(&t).map(|(a, b)| (a - b) * (a - b)).sum::<f32>() / y.len() as f32
            })
            .collect()
    }

    /// The error at each position ([`RndState::errors`]), their mean, and the
    /// mean's gradient with respect to the predictor's parameters.
    fn loss_grad(&self, positions: &[[f32; 2]]) -> (Vec<f32>, f32, Vec<f32>) {
        let mut grad = vec![0.0; self.predictor.params.len()];
        let mut errors = Vec::with_capacity(positions.len());
        let mut loss = 0.0;
        let scale = 1.0 / positions.len() as f32;
        for &p in positions {
            let x = normalise(p);
            let mut activations = Vec::new();
            let y = self.predictor.forward(&x, Some(&mut activations));
            let t = self.target.forward(&x, None);
            let f = y.len() as f32;
            let error = y.iter().zip(&t).map(|(a, b)| (a - b) * (a - b)).sum::<f32>() / f;
            errors.push(error);
            loss += error * scale;
            let g: Vec<f32> = y.iter().zip(&t).map(|(a, b)| 2.0 * (a - b) / f * scale).collect();
            self.predictor.backward(&activations, &g, &mut grad);
        }
        (errors, loss, grad)
    }

    /// Adds `scale · error / σ` to each reward, then trains the predictor one
    /// Adam step (`lr`, β = 0.9, 0.999) on the positions.
    pub(super) fn add(&mut self, scale: f32, lr: f32, positions: &[[f32; 2]], rewards: &mut [f32]) {
        // One pass gives the bonus's errors and the predictor's gradient (the
        // parameters do not change between them).
        let (errors, _, grad) = self.loss_grad(positions);
        for &e in &errors {
            self.seen += 1;
            let d = f64::from(e) - self.mean;
            self.mean += d / self.seen as f64;
            self.m2 += d * (f64::from(e) - self.mean);
        }
        let std = (self.m2 / self.seen as f64).sqrt();
        if std > 0.0 {
            for (r, e) in rewards.iter_mut().zip(errors) {
                *r += scale * (f64::from(e) / std) as f32;
            }
        }
        self.steps += 1;
        let (b1, b2, eps) = (0.9f32, 0.999f32, 1e-8f32);
        let c1 = 1.0 - b1.powi(self.steps.min(1 << 20) as i32);
        let c2 = 1.0 - b2.powi(self.steps.min(1 << 20) as i32);
        for (((p, m), v), g) in self.predictor.params.iter_mut().zip(&mut self.m).zip(&mut self.v).zip(grad) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::bonus::BonusConfig;

    #[test]
    fn the_predictor_gradient_matches_finite_differences() {
        let state = RndState::new(5, 3, 7);
        let positions = [[0.2, 0.7], [0.9, 0.1], [0.5, 0.45]];
        let (errors, _, grad) = state.loss_grad(&positions);
        assert_eq!(errors, state.errors(&positions), "the pass's errors are the bonus's");
        let loss_at = |params: &[f32]| {
            let mut s = state.clone();
            s.predictor.params = params.to_vec();
            f64::from(s.loss_grad(&positions).1)
        };
        let h = 1e-3;
        for i in 0..state.predictor.params.len() {
            let mut up = state.predictor.params.clone();
            up[i] += h;
            let mut down = state.predictor.params.clone();
            down[i] -= h;
            let numeric = (loss_at(&up) - loss_at(&down)) / (2.0 * f64::from(h));
            let analytic = f64::from(grad[i]);
            assert!(
                (numeric - analytic).abs() <= 2e-3 + 0.02 * analytic.abs(),
                "parameter {i}: analytic {analytic}, numeric {numeric}"
            );
        }
    }

    #[test]
    fn a_state_visited_again_and_again_earns_less_than_a_new_one() {
        let oracle = oracle::GaussianBump::new(vec![0.5, 0.5], 0.12, 1.0).unwrap();
        let bonus = BonusConfig::Rnd { scale: 1.0, hidden: 32, features: 8, lr: 1e-3 }.build(&oracle).unwrap();
        let mut state = bonus.state(11);
        let home = [0.2, 0.2, 0.22, 0.21, 0.19, 0.18, 0.21, 0.2];
        let mut r = [0.0; 4];
        let before = state.rnd.as_ref().unwrap().errors(&[[0.2, 0.2]])[0];
        for _ in 0..500 {
            r = [0.0; 4];
            bonus.add(&mut state, &home, 2, &mut r);
        }
        let rnd = state.rnd.as_ref().unwrap();
        let (known, new) = (rnd.errors(&[[0.2, 0.2]])[0], rnd.errors(&[[0.85, 0.8]])[0]);
        assert!(known < 0.1 * before, "the predictor learned the visited state: {before} → {known}");
        assert!(new > 10.0 * known, "a state far away is still novel: {new} against {known}");
        assert!(r.iter().all(|r| r.is_finite() && *r >= 0.0), "{r:?}");
        // The same seed gives the same networks; another gives others.
        assert_eq!(bonus.state(11), bonus.state(11));
        assert_ne!(bonus.state(11), bonus.state(12));
    }
}
