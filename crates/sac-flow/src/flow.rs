//! The normalizing-flow actor (`docs/design.md`; Ghugare & Eysenbach 2025): a shared state
//! encoder, `K` blocks of a PLU invertible linear layer and an affine coupling
//! (RealNVP), and a tanh squash to the action limit, all with exact log-determinants.
//!
//! Sampling direction `z → a`, per block: `x ← x·W` with `W = P·L·(U + diag(s))`,
//! then `x_t ← x_t·exp(S([x_c, e])) + T([x_c, e])`; finally `a = a_max·tanh(x)`.
//! `log π(a|s) = log N(z; 0, σ²I) − Σ log|det|`, computed in the same pass.
//! Every tensor has the agents in front (`[S, B, ·]`, see [`crate::Builder`]).

use tch::{Device, Kind, Tensor};

use crate::Squash;
use crate::batched::{Builder, LayerNorm, Linear, each_agent};
use crate::config::{FlowConfig, LinearInit};
use crate::squash::LN_2PI;

/// The encoder `obs → h → h → e` (LayerNorm + SiLU), shared by every block.
#[derive(Debug)]
struct Encoder {
    l1: Linear,
    n1: LayerNorm,
    l2: Linear,
    n2: LayerNorm,
    out: Linear,
}

impl Encoder {
    fn new(p: &Builder<'_>, obs_dim: i64, hidden: i64, embed: i64) -> Self {
        Self {
            l1: p.linear("l1", obs_dim, hidden),
            n1: p.layer_norm("n1", hidden),
            l2: p.linear("l2", hidden, hidden),
            n2: p.layer_norm("n2", hidden),
            out: p.linear("out", hidden, embed),
        }
    }

    fn forward(&self, obs: &Tensor) -> Tensor {
        let x = self.n1.forward(&self.l1.forward(obs)).silu();
        let x = self.n2.forward(&self.l2.forward(&x)).silu();
        self.out.forward(&x)
    }
}

/// A conditioner MLP of a coupling: `Linear → h, LeakyReLU, LayerNorm, Linear h → h,
/// LeakyReLU, LayerNorm, Linear → out`, the last layer zero-initialised.
#[derive(Debug)]
struct Conditioner {
    l1: Linear,
    n1: LayerNorm,
    l2: Linear,
    n2: LayerNorm,
    out: Linear,
}

impl Conditioner {
    fn new(p: &Builder<'_>, input: i64, hidden: i64, out: i64) -> Self {
        Self {
            l1: p.linear("l1", input, hidden),
            n1: p.layer_norm("n1", hidden),
            l2: p.linear("l2", hidden, hidden),
            n2: p.layer_norm("n2", hidden),
            out: p.zero_linear("out", hidden, out),
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let x = self.n1.forward(&self.l1.forward(x).leaky_relu());
        let x = self.n2.forward(&self.l2.forward(&x).leaky_relu());
        self.out.forward(&x)
    }
}

/// One block: PLU invertible linear layer, then an affine coupling.
#[derive(Debug)]
struct Block {
    /// Fixed permutation matrix `P` (stored, not trained), `[S, d, d]`.
    perm: Tensor,
    /// Free parameters of `L` (strictly lower part used) and `U` (strictly upper).
    lower: Tensor,
    upper: Tensor,
    /// `s = sign·exp(log_abs_s)`; the sign is fixed, `log|s|` is learned.
    log_abs_s: Tensor,
    sign_s: Tensor,
    s_net: Conditioner,
    t_net: Conditioner,
}

impl Block {
    fn new(p: &Builder<'_>, d: i64, embed: i64, hidden: i64, init: LinearInit) -> Self {
        let dev = p.device();
        let opts = (Kind::Float, dev);
        let (perm, lower, upper, s) = match init {
            LinearInit::Identity => {
                (Tensor::eye(d, opts), Tensor::eye(d, opts), Tensor::zeros([d, d], opts), Tensor::ones([d], opts))
            }
            LinearInit::RandomOrthogonal => {
                let (q, _r) = Tensor::linalg_qr(&Tensor::randn([d, d], opts), "reduced");
                let (p, l, u) = Tensor::linalg_lu(&q, true);
                let s = u.diagonal(0, 0, 1);
                (p, l, u.triu(1), s)
            }
        };
        let c = (d + 1) / 2;
        Self {
            perm: p.add("perm", perm, false),
            lower: p.add("lower", lower.tril(-1), true),
            upper: p.add("upper", upper.triu(1), true),
            log_abs_s: p.add("log_abs_s", s.abs().log(), true),
            sign_s: p.add("sign_s", s.sign(), false),
            s_net: Conditioner::new(&p.sub("s"), c + embed, hidden, d - c),
            t_net: Conditioner::new(&p.sub("t"), c + embed, hidden, d - c),
        }
    }

    /// `W = P·L·(U + diag(s))` with unit-diagonal `L`, `[S, d, d]`. The `d × d`
    /// products are taken agent by agent (libtorch's batched kernel for such small
    /// matrices rounds differently from its kernel for one).
    fn weight(&self) -> Tensor {
        let d = self.perm.size()[1];
        let eye = Tensor::eye(d, (Kind::Float, self.perm.device())).to_kind(self.lower.kind());
        let l = self.lower.tril(-1) + &eye;
        let u = self.upper.triu(1)
            + (self.sign_s.to_kind(self.log_abs_s.kind()) * self.log_abs_s.exp()).diag_embed(0, -2, -1);
        let perm = self.perm.to_kind(l.kind());
        each_agent(&[&perm, &l, &u], |[p, l, u]| p.matmul(l).matmul(u))
    }

    /// `z → a` direction; returns the output and `log|det|` per sample.
    fn forward(&self, x: &Tensor, e: &Tensor) -> (Tensor, Tensor) {
        let d = x.size()[2];
        let c = (d + 1) / 2;
        let w = self.weight();
        let y = each_agent(&[x, &w], |[x, w]| x.matmul(w));
        let logdet_linear = self.log_abs_s.sum_dim_intlist([-1].as_slice(), true, self.log_abs_s.kind());
        let (y_c, y_t) = (y.narrow(2, 0, c), y.narrow(2, c, d - c));
        let inp = Tensor::cat(&[&y_c, e], 2);
        let s = self.s_net.forward(&inp);
        let t = self.t_net.forward(&inp);
        let out_t = y_t * s.exp() + t;
        let logdet = s.sum_dim_intlist([-1].as_slice(), false, s.kind()) + logdet_linear;
        (Tensor::cat(&[y_c, out_t], 2), logdet)
    }

    /// `a → z` direction.
    fn inverse(&self, y: &Tensor, e: &Tensor) -> Tensor {
        let d = y.size()[2];
        let c = (d + 1) / 2;
        let (y_c, y_t) = (y.narrow(2, 0, c), y.narrow(2, c, d - c));
        let inp = Tensor::cat(&[&y_c, e], 2);
        let x_t = (y_t - self.t_net.forward(&inp)) * (-self.s_net.forward(&inp)).exp();
        let (x, w_inv) = (Tensor::cat(&[y_c, x_t], 2), self.weight().inverse());
        each_agent(&[&x, &w_inv], |[x, w]| x.matmul(w))
    }
}

/// The normalizing-flow policy.
#[derive(Debug)]
pub struct FlowActor {
    encoder: Encoder,
    blocks: Vec<Block>,
    act_dim: i64,
    squash: Squash,
    base_std: f64,
}

impl FlowActor {
    /// Builds the parameters of the flow of `shape` with `p`, for observations of
    /// `obs_dim` and actions of `act_dim`; `squash` sets the action limit and the
    /// units of `log π`, and `base_std` is the base distribution's `σ`.
    pub fn new(p: &Builder<'_>, obs_dim: i64, act_dim: i64, shape: &FlowConfig, squash: Squash, base_std: f64) -> Self {
        let (hidden, embed) = (shape.hidden as i64, shape.embed as i64);
        let block = |k: usize| Block::new(&p.sub(&format!("block{k}")), act_dim, embed, hidden, shape.linear_init);
        Self {
            encoder: Encoder::new(&p.sub("encoder"), obs_dim, hidden, embed),
            blocks: (0..shape.blocks).map(block).collect(),
            act_dim,
            squash,
            base_std,
        }
    }

    /// The flow before the squash, `z ↦ x`, with `Σ log|det|` of its blocks.
    pub fn transform(&self, obs: &Tensor, z: &Tensor) -> (Tensor, Tensor) {
        let e = self.encoder.forward(obs);
        let mut logdet = Tensor::zeros([z.size()[0], z.size()[1]], (z.kind(), z.device()));
        let mut x = z.shallow_clone();
        for b in &self.blocks {
            let (y, ld) = b.forward(&x, &e);
            x = y;
            logdet += ld;
        }
        (x, logdet)
    }

    /// `a = a_max·tanh(f(z))` and `log π(a|s) = log N(z; 0, σ²I) − Σ log|det|`, in
    /// the squash's units (the normalised or the scaled action).
    pub fn action_and_log_prob(&self, obs: &Tensor, z: &Tensor) -> (Tensor, Tensor) {
        let (x, logdet_flow) = self.transform(obs, z);
        let (a, logdet_squash) = self.squash.forward(&x);
        let sigma = self.base_std;
        let log_base = (z / sigma).square().sum_dim_intlist([-1].as_slice(), false, z.kind()) * -0.5
            - self.act_dim as f64 * (sigma.ln() + 0.5 * LN_2PI);
        (a, log_base - logdet_flow - logdet_squash)
    }

    /// The reparameterised sample `z = σ·ε` for standard normal noise `ε`
    /// (`[S, B, d]`), with its log-probability.
    pub fn sample(&self, obs: &Tensor, noise: &Tensor) -> (Tensor, Tensor) {
        self.action_and_log_prob(obs, &(noise * self.base_std))
    }

    /// The deterministic action: the image of `z = 0`.
    pub fn deterministic(&self, obs: &Tensor) -> Tensor {
        let z = Tensor::zeros([obs.size()[0], obs.size()[1], self.act_dim], (obs.kind(), obs.device()));
        self.action_and_log_prob(obs, &z).0
    }

    /// The base noise `z` that produces action `a` in state `obs` (the inverse flow).
    pub fn inverse(&self, obs: &Tensor, a: &Tensor) -> Tensor {
        let e = self.encoder.forward(obs);
        let y = (a / self.squash.action_limit).clamp(-1.0 + 1e-7, 1.0 - 1e-7).atanh();
        self.blocks.iter().rev().fold(y, |y, b| b.inverse(&y, &e))
    }

    /// Number of blocks `K`.
    pub fn num_blocks(&self) -> usize {
        self.blocks.len()
    }

    /// The device the parameters live on.
    pub fn device(&self) -> Device {
        self.blocks.first().map_or(Device::Cpu, |b| b.perm.device())
    }
}
