"""The SAC update of `benches/update.rs`, in PyTorch eager mode: the peer that
`cargo xtask bench sac` measures in the same run.

Identical networks (flow: shared LayerNorm+SiLU encoder obs->256->256->64, per
block a PLU linear layer and an affine coupling with LeakyReLU+LayerNorm
conditioners; tanh-Gaussian as in CleanRL; twin ReLU critics 256-256), batch 256,
2-D observations and actions, Table 1 hyperparameters, Adam per network, gradient
clipping at 30, Polyak averaging; 2 threads and flushed denormals.

Prints one JSON object per actor: updates per second with PyTorch's default Adam
and with `fused=True`.
"""

import argparse
import json
import math
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

A_MAX = 0.1


class Encoder(nn.Module):
    def __init__(self, obs, hidden, embed):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(obs, hidden), nn.LayerNorm(hidden), nn.SiLU(),
            nn.Linear(hidden, hidden), nn.LayerNorm(hidden), nn.SiLU(),
            nn.Linear(hidden, embed))

    def forward(self, x):
        return self.net(x)


def conditioner(inp, hidden, out):
    last = nn.Linear(hidden, out)
    nn.init.zeros_(last.weight)
    nn.init.zeros_(last.bias)
    return nn.Sequential(nn.Linear(inp, hidden), nn.LeakyReLU(), nn.LayerNorm(hidden),
                         nn.Linear(hidden, hidden), nn.LeakyReLU(), nn.LayerNorm(hidden), last)


class Block(nn.Module):
    def __init__(self, d, embed, hidden):
        super().__init__()
        self.register_buffer("perm", torch.eye(d))
        self.register_buffer("sign_s", torch.ones(d))
        self.lower = nn.Parameter(torch.zeros(d, d))
        self.upper = nn.Parameter(torch.zeros(d, d))
        self.log_abs_s = nn.Parameter(torch.zeros(d))
        c = (d + 1) // 2
        self.c = c
        self.s = conditioner(c + embed, hidden, d - c)
        self.t = conditioner(c + embed, hidden, d - c)

    def forward(self, x, e):
        d = x.shape[1]
        eye = torch.eye(d)
        w = self.perm @ (self.lower.tril(-1) + eye) @ (self.upper.triu(1) + torch.diag(self.sign_s * self.log_abs_s.exp()))
        y = x @ w
        yc, yt = y[:, :self.c], y[:, self.c:]
        inp = torch.cat([yc, e], 1)
        s = self.s(inp)
        out = torch.cat([yc, yt * s.exp() + self.t(inp)], 1)
        return out, s.sum(1) + self.log_abs_s.sum()


class Flow(nn.Module):
    def __init__(self, obs, d, blocks, hidden=256, embed=64):
        super().__init__()
        self.enc = Encoder(obs, hidden, embed)
        self.blocks = nn.ModuleList(Block(d, embed, hidden) for _ in range(blocks))
        self.d = d

    def sample(self, obs):
        z = torch.randn(obs.shape[0], self.d)
        e = self.enc(obs)
        x, logdet = z, torch.zeros(obs.shape[0])
        for b in self.blocks:
            x, ld = b(x, e)
            logdet = logdet + ld
        y = torch.tanh(x)
        logdet = logdet + torch.log(A_MAX * (1 - y.pow(2)) + 1e-6).sum(1)
        log_base = -0.5 * z.pow(2).sum(1) - self.d * 0.5 * math.log(2 * math.pi)
        return y * A_MAX, log_base - logdet


class Gaussian(nn.Module):
    def __init__(self, obs, d, hidden=256):
        super().__init__()
        self.l1, self.l2 = nn.Linear(obs, hidden), nn.Linear(hidden, hidden)
        self.mean, self.log_std = nn.Linear(hidden, d), nn.Linear(hidden, d)

    def sample(self, obs):
        h = F.relu(self.l2(F.relu(self.l1(obs))))
        mean = self.mean(h)
        log_std = -5 + 0.5 * 7 * (torch.tanh(self.log_std(h)) + 1)
        std = log_std.exp()
        u = mean + std * torch.randn_like(mean)
        y = torch.tanh(u)
        logp = (-0.5 * ((u - mean) / std).pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(1)
        logp = logp - torch.log(A_MAX * (1 - y.pow(2)) + 1e-6).sum(1)
        return y * A_MAX, logp


class Q(nn.Module):
    def __init__(self, obs, d, hidden=256):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(obs + d, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, o, a):
        return self.net(torch.cat([o, a / A_MAX], 1)).squeeze(1)


class Sac:
    def __init__(self, actor, fused):
        self.actor = actor
        self.q1, self.q2 = Q(2, 2), Q(2, 2)
        self.t1, self.t2 = Q(2, 2), Q(2, 2)
        self.t1.load_state_dict(self.q1.state_dict())
        self.t2.load_state_dict(self.q2.state_dict())
        self.log_alpha = torch.tensor([math.log(0.1)], requires_grad=True)
        kw = {"fused": True} if fused else {}
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=1e-6, **kw)
        self.q_opt = torch.optim.Adam(list(self.q1.parameters()) + list(self.q2.parameters()), lr=5e-4, **kw)
        self.a_opt = torch.optim.Adam([self.log_alpha], lr=2e-3, **kw)

    def update(self, o, a, r, o2, term):
        with torch.no_grad():
            a2, lp2 = self.actor.sample(o2)
            v = torch.min(self.t1(o2, a2), self.t2(o2, a2)) - self.log_alpha.exp() * lp2
            y = r + 0.99 * (1 - term) * v
        q_loss = F.mse_loss(self.q1(o, a), y) + F.mse_loss(self.q2(o, a), y)
        self.q_opt.zero_grad()
        q_loss.backward()
        torch.nn.utils.clip_grad_norm_(list(self.q1.parameters()) + list(self.q2.parameters()), 30.0)
        self.q_opt.step()
        alpha = self.log_alpha.exp().detach()
        api, lp = self.actor.sample(o)
        actor_loss = (alpha * lp - torch.min(self.q1(o, api), self.q2(o, api))).mean()
        self.actor_opt.zero_grad()
        actor_loss.backward()
        torch.nn.utils.clip_grad_norm_(self.actor.parameters(), 30.0)
        self.actor_opt.step()
        alpha_loss = (-self.log_alpha * (lp.detach() - 8.0)).mean()
        self.a_opt.zero_grad()
        alpha_loss.backward()
        self.a_opt.step()
        with torch.no_grad():
            for t, s in zip(list(self.t1.parameters()) + list(self.t2.parameters()), list(self.q1.parameters()) + list(self.q2.parameters())):
                t.mul_(1 - 1e-4).add_(s, alpha=1e-4)


def measure(make_actor, fused, seconds):
    torch.manual_seed(0)
    sac = Sac(make_actor(), fused)
    o = torch.rand(256, 2)
    a = torch.rand(256, 2) * 0.2 - 0.1
    r = torch.rand(256)
    o2 = (o + 0.01).clamp(max=1)
    term = torch.zeros(256)
    for _ in range(3):
        sac.update(o, a, r, o2, term)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or n < 3:
        sac.update(o, a, r, o2, term)
        n += 1
    return n / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    actors = {
        "gaussian": lambda: Gaussian(2, 2),
        "flow_k4": lambda: Flow(2, 2, 4),
        "flow_k32": lambda: Flow(2, 2, 32),
        "flow_k64": lambda: Flow(2, 2, 64),
    }
    for name, make in actors.items():
        default = measure(make, False, args.seconds)
        fused = measure(make, True, args.seconds)
        print(json.dumps({"actor": name, "updates_per_s_default_adam": default, "updates_per_s_fused_adam": fused, "torch": torch.__version__, "threads": args.threads}), flush=True)


if __name__ == "__main__":
    main()
