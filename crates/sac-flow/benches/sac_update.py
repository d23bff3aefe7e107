"""The SAC update of `benches/update.rs`, in PyTorch eager mode: the peer that
`cargo xtask bench sac` measures in the same run.

`S` agents are trained as one, the way `vmap` users batch seeds: every parameter
has the agents in front (`[S, out, in]` weights, `baddbmm` products), every agent
has its own Adam moments, temperature and gradient-norm clip, and the losses are
summed over agents (each agent's gradient lands in its own slice). `S = 1` is the
single learner.

Identical networks to `benches/update.rs` (flow: shared LayerNorm+SiLU encoder
obs->256->256->64, per block a PLU linear layer and an affine coupling with
LeakyReLU+LayerNorm conditioners; tanh-Gaussian as in CleanRL; twin ReLU critics
256-256), batch 256 per agent, 2-D observations and actions, Table 1
hyperparameters, gradient clipping at 30, Polyak averaging; 2 threads and flushed
denormals.

Prints one JSON object per actor and `S`: updates per second with PyTorch's
default Adam and with `fused=True`, seed-updates per second (`S` times that), the
floating-point operations of one seed-update's matrix products (forward and
backward, counted by `torch.utils.flop_counter`), and what fraction of the
machine's ceiling that rate is: the ceiling is a large single-precision matrix
product (2048^3) on the same threads, measured first. `--ceiling-only` measures
and prints that alone (`cargo xtask bench sac` does, before and after the whole
run, to show how far the host's speed moved in between).
"""

import argparse
import json
import math
import time
import warnings

# The venv holds torch alone; nothing here converts to or from numpy arrays.
warnings.filterwarnings("ignore", message="Failed to initialize NumPy")

import torch  # noqa: E402
import torch.nn as nn  # noqa: E402
import torch.nn.functional as F  # noqa: E402

A_MAX = 0.1


class Linear(nn.Module):
    """`[S, B, in] -> [S, B, out]`, PyTorch's default initialisation per agent."""

    def __init__(self, s, inp, out, zero=False):
        super().__init__()
        bound = 1.0 / math.sqrt(inp)
        self.weight = nn.Parameter(torch.zeros(s, out, inp) if zero else torch.empty(s, out, inp).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.zeros(s, out) if zero else torch.empty(s, out).uniform_(-bound, bound))

    def forward(self, x):
        return torch.baddbmm(self.bias.unsqueeze(1), x, self.weight.transpose(1, 2))


class LayerNorm(nn.Module):
    def __init__(self, s, width):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(s, width))
        self.bias = nn.Parameter(torch.zeros(s, width))
        self.width = width

    def forward(self, x):
        return F.layer_norm(x, [self.width]) * self.weight.unsqueeze(1) + self.bias.unsqueeze(1)


class Encoder(nn.Module):
    def __init__(self, s, obs, hidden, embed):
        super().__init__()
        self.net = nn.Sequential(
            Linear(s, obs, hidden), LayerNorm(s, hidden), nn.SiLU(),
            Linear(s, hidden, hidden), LayerNorm(s, hidden), nn.SiLU(),
            Linear(s, hidden, embed))

    def forward(self, x):
        return self.net(x)


def conditioner(s, inp, hidden, out):
    return nn.Sequential(Linear(s, inp, hidden), nn.LeakyReLU(), LayerNorm(s, hidden),
                         Linear(s, hidden, hidden), nn.LeakyReLU(), LayerNorm(s, hidden),
                         Linear(s, hidden, out, zero=True))


class Block(nn.Module):
    def __init__(self, s, d, embed, hidden):
        super().__init__()
        self.register_buffer("perm", torch.eye(d).repeat(s, 1, 1))
        self.register_buffer("sign_s", torch.ones(s, d))
        self.lower = nn.Parameter(torch.zeros(s, d, d))
        self.upper = nn.Parameter(torch.zeros(s, d, d))
        self.log_abs_s = nn.Parameter(torch.zeros(s, d))
        c = (d + 1) // 2
        self.c = c
        self.s = conditioner(s, c + embed, hidden, d - c)
        self.t = conditioner(s, c + embed, hidden, d - c)

    def forward(self, x, e):
        d = x.shape[2]
        eye = torch.eye(d)
        u = self.upper.triu(1) + torch.diag_embed(self.sign_s * self.log_abs_s.exp())
        w = self.perm @ (self.lower.tril(-1) + eye) @ u
        y = x @ w
        yc, yt = y[..., :self.c], y[..., self.c:]
        inp = torch.cat([yc, e], 2)
        s = self.s(inp)
        out = torch.cat([yc, yt * s.exp() + self.t(inp)], 2)
        return out, s.sum(2) + self.log_abs_s.sum(1, keepdim=True)


class Flow(nn.Module):
    def __init__(self, s, obs, d, blocks, hidden=256, embed=64):
        super().__init__()
        self.enc = Encoder(s, obs, hidden, embed)
        self.blocks = nn.ModuleList(Block(s, d, embed, hidden) for _ in range(blocks))
        self.d = d

    def sample(self, obs):
        z = torch.randn(obs.shape[0], obs.shape[1], self.d)
        e = self.enc(obs)
        x, logdet = z, torch.zeros(obs.shape[0], obs.shape[1])
        for b in self.blocks:
            x, ld = b(x, e)
            logdet = logdet + ld
        y = torch.tanh(x)
        logdet = logdet + torch.log(1 - y.pow(2) + 1e-6).sum(2)
        log_base = -0.5 * z.pow(2).sum(2) - self.d * 0.5 * math.log(2 * math.pi)
        return y * A_MAX, log_base - logdet


class Gaussian(nn.Module):
    def __init__(self, s, obs, d, hidden=256):
        super().__init__()
        self.l1, self.l2 = Linear(s, obs, hidden), Linear(s, hidden, hidden)
        self.mean, self.log_std = Linear(s, hidden, d), Linear(s, hidden, d)

    def sample(self, obs):
        h = F.relu(self.l2(F.relu(self.l1(obs))))
        mean = self.mean(h)
        log_std = -5 + 0.5 * 7 * (torch.tanh(self.log_std(h)) + 1)
        std = log_std.exp()
        u = mean + std * torch.randn_like(mean)
        y = torch.tanh(u)
        logp = (-0.5 * ((u - mean) / std).pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(2)
        logp = logp - torch.log(1 - y.pow(2) + 1e-6).sum(2)
        return y * A_MAX, logp


class Q(nn.Module):
    def __init__(self, s, obs, d, hidden=256):
        super().__init__()
        self.net = nn.Sequential(Linear(s, obs + d, hidden), nn.ReLU(), Linear(s, hidden, hidden), nn.ReLU(), Linear(s, hidden, 1))

    def forward(self, o, a):
        return self.net(torch.cat([o, a / A_MAX], 2)).squeeze(2)


def clip_per_agent(params, max_norm):
    """Each agent's gradients scaled to a joint norm of at most `max_norm`."""
    grads = [p.grad for p in params if p.grad is not None]
    s = grads[0].shape[0]
    norms = torch.stack([g.reshape(s, -1).norm(dim=1) for g in grads]).norm(dim=0)
    coef = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(coef.view(s, *([1] * (g.dim() - 1))))


class Sac:
    def __init__(self, s, actor, fused):
        self.actor = actor
        self.q1, self.q2 = Q(s, 2, 2), Q(s, 2, 2)
        self.t1, self.t2 = Q(s, 2, 2), Q(s, 2, 2)
        self.t1.load_state_dict(self.q1.state_dict())
        self.t2.load_state_dict(self.q2.state_dict())
        self.log_alpha = torch.full((s, 1), math.log(0.1), requires_grad=True)
        kw = {"fused": True} if fused else {}
        self.q_params = list(self.q1.parameters()) + list(self.q2.parameters())
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=1e-6, **kw)
        self.q_opt = torch.optim.Adam(self.q_params, lr=5e-4, **kw)
        self.a_opt = torch.optim.Adam([self.log_alpha], lr=2e-3, **kw)

    def update(self, o, a, r, o2, term):
        with torch.no_grad():
            a2, lp2 = self.actor.sample(o2)
            v = torch.min(self.t1(o2, a2), self.t2(o2, a2)) - self.log_alpha.exp() * lp2
            y = r + 0.99 * (1 - term) * v
        q_loss = ((self.q1(o, a) - y).pow(2).mean(1) + (self.q2(o, a) - y).pow(2).mean(1)).sum()
        self.q_opt.zero_grad()
        q_loss.backward()
        clip_per_agent(self.q_params, 30.0)
        self.q_opt.step()
        alpha = self.log_alpha.exp().detach()
        api, lp = self.actor.sample(o)
        actor_loss = (alpha * lp - torch.min(self.q1(o, api), self.q2(o, api))).mean(1).sum()
        self.actor_opt.zero_grad()
        actor_loss.backward()
        clip_per_agent(list(self.actor.parameters()), 30.0)
        self.actor_opt.step()
        alpha_loss = (-self.log_alpha * (lp.detach() - 8.0)).mean(1).sum()
        self.a_opt.zero_grad()
        alpha_loss.backward()
        self.a_opt.step()
        with torch.no_grad():
            for t, s in zip(list(self.t1.parameters()) + list(self.t2.parameters()), self.q_params):
                t.mul_(1 - 1e-4).add_(s, alpha=1e-4)


def measure(s, make_actor, fused, seconds):
    torch.manual_seed(0)
    sac = Sac(s, make_actor(s), fused)
    o = torch.rand(s, 256, 2)
    a = torch.rand(s, 256, 2) * 0.2 - 0.1
    r = torch.rand(s, 256)
    o2 = (o + 0.01).clamp(max=1)
    term = torch.zeros(s, 256)
    for _ in range(3):
        sac.update(o, a, r, o2, term)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or n < 3:
        sac.update(o, a, r, o2, term)
        n += 1
    return n / (time.perf_counter() - start)


def gemm_ceiling(seconds):
    """GFLOP/s of a 2048^3 float32 matrix product: what these cores reach at best."""
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    a @ b
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or n < 3:
        a @ b
        n += 1
    return n * 2 * 2048**3 / (time.perf_counter() - start) / 1e9


def flops_per_seed_update(s, make_actor):
    """Matrix-product FLOPs of one update of `s` agents, divided by `s`."""
    from torch.utils.flop_counter import FlopCounterMode
    torch.manual_seed(0)
    sac = Sac(s, make_actor(s), False)
    o = torch.rand(s, 256, 2)
    args = (o, torch.rand(s, 256, 2) * 0.2 - 0.1, torch.rand(s, 256), (o + 0.01).clamp(max=1), torch.zeros(s, 256))
    counter = FlopCounterMode(display=False)
    with counter:
        sac.update(*args)
    return counter.get_total_flops() / s


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--ceiling-only", action="store_true",
                        help="measure and print only the 2048^3 matrix product's rate")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    if args.ceiling_only:
        print(json.dumps({"gemm_2048_gflops": gemm_ceiling(args.seconds), "threads": args.threads}), flush=True)
        return
    actors = [
        ("gaussian", [1, 8], lambda s: Gaussian(s, 2, 2)),
        ("flow_k4", [1, 8], lambda s: Flow(s, 2, 2, 4)),
        ("flow_k32", [1], lambda s: Flow(s, 2, 2, 32)),
        ("flow_k64", [1], lambda s: Flow(s, 2, 2, 64)),
    ]
    ceiling = gemm_ceiling(args.seconds)
    print(json.dumps({"gemm_2048_gflops": ceiling, "threads": args.threads}), flush=True)
    for name, agents, make in actors:
        for s in agents:
            default = measure(s, make, False, args.seconds)
            fused = measure(s, make, True, args.seconds)
            flops = flops_per_seed_update(s, make)
            print(json.dumps({
                "actor": name, "agents": s,
                "updates_per_s_default_adam": default, "updates_per_s_fused_adam": fused,
                "seed_updates_per_s_default_adam": s * default, "seed_updates_per_s_fused_adam": s * fused,
                "gflop_per_seed_update": flops / 1e9,
                "fraction_of_ceiling_fused_adam": s * fused * flops / (ceiling * 1e9),
                "torch": torch.__version__, "threads": args.threads,
            }), flush=True)


if __name__ == "__main__":
    main()
