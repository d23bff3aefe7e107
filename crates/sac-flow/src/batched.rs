//! Parameters of `S` independent agents held as one set of tensors: every
//! parameter has a leading agent dimension (`[S, out, in]` weights, `[S, out]`
//! biases) and every activation is `[S, B, ·]`, so one batched matrix product
//! serves all agents. Agents share the kernels and nothing else.
//!
//! Initialisation is per agent: [`Builder`] first records each agent's values,
//! drawn from libtorch's generator after reseeding it from that agent's seed, in
//! the order a single agent creates them, and then stacks them. Agent `k` of a
//! batch therefore starts from exactly the parameters a learner of its seed alone
//! starts from.

use std::cell::RefCell;
use std::rc::Rc;

use tch::nn::{self, init::DEFAULT_KAIMING_UNIFORM};
use tch::{Device, Kind, Tensor};

/// What a [`Builder`] does with each parameter value it is given.
enum Mode<'a> {
    /// Registers it in the store as one agent (`[1, ·]`).
    Direct(&'a nn::VarStore),
    /// Keeps it, in creation order, as one agent's value.
    Record(Vec<Tensor>),
    /// Registers the `next`-th recorded value of every agent, stacked.
    Stack { store: &'a nn::VarStore, agents: Vec<Vec<Tensor>>, next: usize },
}

/// Creates the parameters of a network for one or more agents (see the module
/// docs). Networks take a builder in their constructor and ask it for each
/// parameter in a fixed order.
pub struct Builder<'a> {
    mode: Rc<RefCell<Mode<'a>>>,
    prefix: String,
    device: Device,
}

impl<'a> Builder<'a> {
    /// One agent whose parameters go straight into `store`, drawn from libtorch's
    /// generator as it is.
    pub fn new(store: &'a nn::VarStore) -> Self {
        Self { mode: Rc::new(RefCell::new(Mode::Direct(store))), prefix: String::new(), device: store.device() }
    }

    /// A recorder of one agent's values on `device`.
    pub(crate) fn record(device: Device) -> Self {
        Self { mode: Rc::new(RefCell::new(Mode::Record(Vec::new()))), prefix: String::new(), device }
    }

    /// The values a recorder was given, in order.
    pub(crate) fn recorded(self) -> Vec<Tensor> {
        match &mut *self.mode.borrow_mut() {
            Mode::Record(values) => std::mem::take(values),
            _ => Vec::new(),
        }
    }

    /// A builder that registers the agents' recorded values, stacked, in `store`.
    pub(crate) fn stack(store: &'a nn::VarStore, agents: Vec<Vec<Tensor>>) -> Self {
        let mode = Mode::Stack { store, agents, next: 0 };
        Self { mode: Rc::new(RefCell::new(mode)), prefix: String::new(), device: store.device() }
    }

    /// The builder for the sub-network `name` (its parameters are named `name.…`).
    pub fn sub(&self, name: &str) -> Self {
        Self { mode: Rc::clone(&self.mode), prefix: format!("{}{name}.", self.prefix), device: self.device }
    }

    /// Where the parameters live.
    pub fn device(&self) -> Device {
        self.device
    }

    /// A parameter called `name` whose value for one agent is `value`; it comes back
    /// with the agent dimension in front. `value` must be the same shape for every
    /// agent.
    pub fn add(&self, name: &str, value: Tensor, trainable: bool) -> Tensor {
        let full = format!("{}{name}", self.prefix);
        let mut mode = self.mode.borrow_mut();
        match &mut *mode {
            Mode::Record(values) => {
                let batched = value.unsqueeze(0);
                values.push(value);
                batched
            }
            Mode::Direct(store) => register(store, &full, value.unsqueeze(0), trainable),
            Mode::Stack { store, agents, next } => {
                let parts: Vec<&Tensor> = agents.iter().map(|a| &a[*next]).collect();
                *next += 1;
                register(store, &full, Tensor::stack(&parts, 0), trainable)
            }
        }
    }

    /// A fully connected layer `in → out` named `name`, initialised as
    /// `tch::nn::linear` does (bias first, uniform in `±1/√in`, then a
    /// Kaiming-uniform weight), so one agent draws exactly what that layer draws.
    pub fn linear(&self, name: &str, input: i64, output: i64) -> Linear {
        let p = self.sub(name);
        let bound = 1.0 / (input as f64).sqrt();
        let bias = nn::init::init(nn::Init::Uniform { lo: -bound, up: bound }, &[output], self.device);
        let bias = p.add("bias", bias, true);
        let weight = nn::init::init(DEFAULT_KAIMING_UNIFORM, &[output, input], self.device);
        Linear { weight: p.add("weight", weight, true), bias }
    }

    /// A fully connected layer with zero weight and bias.
    pub fn zero_linear(&self, name: &str, input: i64, output: i64) -> Linear {
        let p = self.sub(name);
        let opts = (Kind::Float, self.device);
        let bias = p.add("bias", Tensor::zeros([output], opts), true);
        Linear { weight: p.add("weight", Tensor::zeros([output, input], opts), true), bias }
    }

    /// A layer normalisation over `width` features with a learned scale (ones) and
    /// shift (zeros), as `tch::nn::layer_norm`.
    pub fn layer_norm(&self, name: &str, width: i64) -> LayerNorm {
        let p = self.sub(name);
        let opts = (Kind::Float, self.device);
        let weight = p.add("weight", Tensor::ones([width], opts), true);
        LayerNorm { weight, bias: p.add("bias", Tensor::zeros([width], opts), true), width }
    }
}

/// Adds `value` to `store` under the dotted name `full`.
fn register(store: &nn::VarStore, full: &str, value: Tensor, trainable: bool) -> Tensor {
    let mut segments: Vec<&str> = full.split('.').collect();
    let last = segments.pop().expect("a parameter has a name");
    let path = segments.iter().fold(store.root(), |p, s| p.sub(s));
    path.add(last, value, trainable)
}

/// `y = x·Wᵀ + b` for every agent at once: `x` is `[S, B, in]`, `W` is
/// `[S, out, in]` and `b` is `[S, out]`.
#[derive(Debug)]
pub struct Linear {
    /// `[S, out, in]`.
    pub weight: Tensor,
    /// `[S, out]`.
    pub bias: Tensor,
}

impl Linear {
    /// `[S, B, in] → [S, B, out]`, one batched product with the bias added in it.
    ///
    /// A layer with one output (a critic's head) is a matrix-vector product, which
    /// libtorch computes with another kernel for one matrix than for a batch of
    /// them; it is computed agent by agent, so that every agent's numbers are
    /// exactly those of a learner of its own whatever the batch (as they are for
    /// the batched products, which compute each agent's slice as one matrix).
    pub fn forward(&self, x: &Tensor) -> Tensor {
        if self.bias.size()[1] == 1 {
            return each_agent(&[x, &self.weight, &self.bias], |[x, w, b]| x.linear(w, Some(b)));
        }
        self.bias.unsqueeze(1).baddbmm(x, &self.weight.transpose(1, 2), 1.0, 1.0)
    }
}

/// `f` of every agent's slices of `inputs` (agents in front), stacked: for the
/// few operations whose batched kernel computes a slice differently from the
/// kernel for one agent. The slices come from `unbind`, whose gradient is a stack
/// of the slices' gradients (a `select` would add a zero-filled tensor of the
/// whole input per agent).
pub fn each_agent<const N: usize>(inputs: &[&Tensor; N], f: impl Fn(&[Tensor; N]) -> Tensor) -> Tensor {
    let slices: Vec<Vec<Tensor>> = inputs.iter().map(|t| t.unbind(0)).collect();
    let agents = slices[0].len();
    let each: Vec<Tensor> = (0..agents).map(|k| f(&std::array::from_fn(|i| slices[i][k].shallow_clone()))).collect();
    Tensor::stack(&each, 0)
}

/// Layer normalisation over the last dimension with each agent's scale and shift.
#[derive(Debug)]
pub struct LayerNorm {
    /// `[S, width]`, the scale.
    pub weight: Tensor,
    /// `[S, width]`, the shift.
    pub bias: Tensor,
    width: i64,
}

impl LayerNorm {
    /// `[S, B, width] → [S, B, width]`, with libtorch's `ε = 10⁻⁵`: libtorch's
    /// fused kernel, agent by agent (its scale and shift are one agent's), so that
    /// every agent computes what a learner of its own computes.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        each_agent(&[x, &self.weight, &self.bias], |[x, w, b]| x.layer_norm([self.width], Some(w), Some(b), 1e-5, true))
    }
}
