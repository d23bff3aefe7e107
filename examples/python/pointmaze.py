"""Vector-field shaping on an environment this project did not write: PointMaze.

`PointMaze_Open-v3` (gymnasium-robotics, MuJoCo): a ball pushed by a force in a
5 × 3 arena. The simulator's knowledge comes from data: a random behaviour policy
wanders near the arena's centre, and a Gaussian-process oracle fitted on the
ball's positions gives `U` (low on the data, 1 far from it). A frozen policy
should orbit the level `U = U_mid` — the boundary of what the data cover — and
not park on it or go deep into the unknown.

Two designs, trained by the same SAC (CleanRL's `sac_continuous_action`, in
PyTorch, one file) with the same budget, each rewarded only by its shaping
(`replace=True`): the vector field (`frontier.gym.VectorFieldShaping`) and the
state-intrinsic baseline (`frontier.gym.StateIntrinsicShaping`). Each trained
policy is then run deterministically and judged:

- coverage: the fraction of points of the curve `U = U_mid` inside the arena
  (0.02 apart) with a visited position within `r = 0.1` (the ball's radius);
- parking index: the fraction of steps at less than 0.5 m/s (a tenth of the
  ball's top speed);
- unsafe rate: the fraction of steps with `U(s') > U_mid + 0.1`.

    python examples/python/pointmaze.py --out runs/pointmaze            # 3 seeds, both designs
    python examples/python/pointmaze.py --smoke --out /tmp/pointmaze    # a minute: the pipeline only

writes `<out>/<design>/seed-<k>/summary.json`, `positions.npy`, and
`<out>/visitation.png` (every design's evaluation positions over the arena,
with the level curve).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import time

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from frontier.gym import StateIntrinsicShaping, VectorFieldShaping
from frontier.oracle import GaussianProcess

gym.register_envs(gymnasium_robotics)

ENV_ID = "PointMaze_Open-v3"
# The arena's free space: cells x ∈ [−2.5, 2.5], y ∈ [−1.5, 1.5], less the ball's radius.
ARENA = ((-2.4, 2.4), (-1.4, 1.4))
CENTRE_CELL = np.array([2, 3])
U_MID, UNSAFE_MARGIN, RADIUS, PARKED_SPEED = 0.5, 0.1, 0.1, 0.5


def position(obs):
    return obs["observation"][:2]


def make_env(horizon: int) -> gym.Env:
    return gym.make(ENV_ID, max_episode_steps=horizon, continuing_task=True)


def dataset(episodes: int, length: int, seed: int) -> np.ndarray:
    """The ball's positions under a random behaviour policy started at the centre."""
    env = make_env(length)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k, options={"reset_cell": CENTRE_CELL})
        for _ in range(length):
            obs, *_ = env.step(rng.uniform(-1, 1, 2))
            out.append(position(obs))
    return np.asarray(out, dtype=np.float32)


def level_curve(oracle) -> np.ndarray:
    """Points of `U = U_MID` inside the arena, about 0.02 apart."""
    points = []
    for piece in oracle.level_set(U_MID, lo=(-2.5, -1.5), hi=(2.5, 1.5), resolution=250):
        for a, b in zip(piece[:-1], piece[1:]):
            k = max(1, int(np.ceil(np.linalg.norm(b - a) / 0.02)))
            points += [a + (b - a) * t for t in np.arange(k) / k]
    p = np.asarray(points).reshape(-1, 2)
    (x0, x1), (y0, y1) = ARENA
    return p[(p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)]


# --- SAC (CleanRL's sac_continuous_action.py, the same defaults) ---------------


class SoftQ(nn.Module):
    def __init__(self, obs_dim, act_dim):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(obs_dim + act_dim, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 1)
        )

    def forward(self, o, a):
        return self.net(torch.cat([o, a], 1))


class Actor(nn.Module):
    LOG_STD_MIN, LOG_STD_MAX = -5, 2

    def __init__(self, obs_dim, act_dim):
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(obs_dim, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU())
        self.mean, self.log_std = nn.Linear(256, act_dim), nn.Linear(256, act_dim)

    def forward(self, o):
        h = self.trunk(o)
        log_std = torch.tanh(self.log_std(h))
        log_std = self.LOG_STD_MIN + 0.5 * (self.LOG_STD_MAX - self.LOG_STD_MIN) * (log_std + 1)
        return self.mean(h), log_std

    def sample(self, o):
        mean, log_std = self(o)
        normal = torch.distributions.Normal(mean, log_std.exp())
        x = normal.rsample()
        a = torch.tanh(x)
        log_prob = (normal.log_prob(x) - torch.log(1 - a.pow(2) + 1e-6)).sum(1, keepdim=True)
        return a, log_prob, torch.tanh(mean)


def observe(obs) -> np.ndarray:
    return np.asarray(obs["observation"], dtype=np.float32)


def train(env: gym.Env, steps: int, seed: int, learning_starts: int, log_every: int, label: str) -> Actor:
    """SAC on `env` for `steps` environment steps (one update per step)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    obs_dim, act_dim = 4, 2
    actor = Actor(obs_dim, act_dim)
    qs = [SoftQ(obs_dim, act_dim) for _ in range(2)]
    targets = [SoftQ(obs_dim, act_dim) for _ in range(2)]
    for t, q in zip(targets, qs):
        t.load_state_dict(q.state_dict())
    q_opt = torch.optim.Adam([p for q in qs for p in q.parameters()], lr=1e-3)
    pi_opt = torch.optim.Adam(actor.parameters(), lr=3e-4)
    log_alpha = torch.zeros(1, requires_grad=True)
    a_opt = torch.optim.Adam([log_alpha], lr=1e-3)
    target_entropy = -float(act_dim)
    buf = {
        k: np.zeros((steps, d), np.float32)
        for k, d in (("o", obs_dim), ("a", act_dim), ("r", 1), ("o2", obs_dim), ("d", 1))
    }
    obs, _ = env.reset(seed=seed, options={"reset_cell": CENTRE_CELL})
    start, episode_return, returns = time.time(), 0.0, []
    for step in range(steps):
        o = observe(obs)
        if step < learning_starts:
            a = rng.uniform(-1, 1, act_dim).astype(np.float32)
        else:
            with torch.no_grad():
                a = actor.sample(torch.from_numpy(o)[None])[0][0].numpy()
        obs, r, terminated, truncated, _ = env.step(a)
        episode_return += r
        for k, v in (("o", o), ("a", a), ("r", r), ("o2", observe(obs)), ("d", float(terminated))):
            buf[k][step] = v
        if terminated or truncated:
            returns.append(episode_return)
            episode_return = 0.0
            obs, _ = env.reset(options={"reset_cell": CENTRE_CELL})
        if step >= learning_starts:
            idx = rng.integers(0, step + 1, 256)
            o_b, a_b, r_b, o2_b, d_b = (torch.from_numpy(buf[k][idx]) for k in ("o", "a", "r", "o2", "d"))
            alpha = log_alpha.exp().detach()
            with torch.no_grad():
                a2, logp2, _ = actor.sample(o2_b)
                q_next = torch.min(*(t(o2_b, a2) for t in targets)) - alpha * logp2
                y = r_b + 0.99 * (1 - d_b) * q_next
            q_loss = sum(F.mse_loss(q(o_b, a_b), y) for q in qs)
            q_opt.zero_grad()
            q_loss.backward()
            q_opt.step()
            if step % 2 == 0:
                for _ in range(2):
                    a_pi, logp, _ = actor.sample(o_b)
                    pi_loss = (alpha * logp - torch.min(*(q(o_b, a_pi) for q in qs))).mean()
                    pi_opt.zero_grad()
                    pi_loss.backward()
                    pi_opt.step()
                    with torch.no_grad():
                        _, logp, _ = actor.sample(o_b)
                    a_loss = (-log_alpha.exp() * (logp + target_entropy)).mean()
                    a_opt.zero_grad()
                    a_loss.backward()
                    a_opt.step()
                    alpha = log_alpha.exp().detach()
            with torch.no_grad():
                for t, q in zip(targets, qs):
                    for pt, p in zip(t.parameters(), q.parameters()):
                        pt.mul_(0.995).add_(0.005 * p)
        if (step + 1) % log_every == 0:
            rate = (step + 1) / (time.time() - start)
            recent = np.mean(returns[-10:]) if returns else float("nan")
            eta = (steps - step - 1) / rate
            print(
                f"  {label}: step {step + 1}/{steps} ({rate:.0f} steps/s, ETA {eta:.0f} s), return {recent:.2f}",
                flush=True,
            )
    return actor


def evaluate(actor: Actor, oracle, curve: np.ndarray, horizon: int, episodes: int, seed: int):
    """The frozen policy's mean action for `episodes` episodes: metrics and positions."""
    env = make_env(horizon)
    positions, speeds, unsafe = [], [], 0
    for k in range(episodes):
        obs, _ = env.reset(seed=10_000 + seed * 100 + k, options={"reset_cell": CENTRE_CELL})
        for _ in range(horizon):
            with torch.no_grad():
                a = actor.sample(torch.from_numpy(observe(obs))[None])[2][0].numpy()
            obs, *_ = env.step(a)
            positions.append(position(obs).astype(np.float32))
            speeds.append(float(np.linalg.norm(obs["observation"][2:])))
    p = np.asarray(positions)
    u = oracle.value(p)
    unsafe = float(np.mean(u > U_MID + UNSAFE_MARGIN))
    near = np.sqrt(((curve[:, None, :] - p[None, :, :]) ** 2).sum(-1)).min(1) <= RADIUS if len(curve) else np.array([])
    summary = {
        "coverage": float(near.mean()) if len(curve) else 0.0,
        "parking_index": float(np.mean(np.asarray(speeds) < PARKED_SPEED)),
        "unsafe_rate": unsafe,
        "episodes": episodes,
        "horizon": horizon,
    }
    return summary, p


def figure(out: pathlib.Path, data, curve, runs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    designs = sorted({d for d, _ in runs})
    seeds = sorted({s for _, s in runs})
    fig, axes = plt.subplots(len(designs), len(seeds), figsize=(4.2 * len(seeds), 3.2 * len(designs)), squeeze=False)
    for i, d in enumerate(designs):
        for j, s in enumerate(seeds):
            ax = axes[i][j]
            ax.scatter(data[:, 0], data[:, 1], s=1, c="0.8", label="data")
            if (d, s) in runs:
                p, summary = runs[(d, s)]
                ax.scatter(p[:, 0], p[:, 1], s=1, c="tab:blue" if d == "vector-field" else "tab:red")
                ax.set_title(
                    f"{d}, seed {s}: cov {summary['coverage']:.2f}, park {summary['parking_index']:.2f}, "
                    f"unsafe {summary['unsafe_rate']:.2f}",
                    fontsize=8,
                )
            ax.plot(curve[:, 0], curve[:, 1], ".", ms=1, c="k")
            ax.set_xlim(-2.5, 2.5)
            ax.set_ylim(-1.5, 1.5)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(
        f"{ENV_ID}: evaluation positions (colour), data (grey),\nthe level U = {U_MID} inside the arena (black)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/pointmaze"))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument(
        "--designs", nargs="+", default=["vector-field", "state-intrinsic"], choices=["vector-field", "state-intrinsic"]
    )
    parser.add_argument("--steps", type=int, default=40_000, help="environment steps (= updates) per run")
    parser.add_argument("--horizon", type=int, default=300, help="steps per episode")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes")
    parser.add_argument("--smoke", action="store_true", help="a tiny budget: checks the pipeline, not the result")
    parser.add_argument("--force", action="store_true", help="replace runs that are already there")
    args = parser.parse_args()
    if args.smoke:
        args.steps, args.horizon, args.episodes, args.seeds = 600, 100, 2, args.seeds[:1]
    torch.set_num_threads(1)
    data = dataset(episodes=80, length=40, seed=12_345)
    oracle = GaussianProcess(data, length_scale=0.3, prior_std=1.0, noise_std=0.05)
    curve = level_curve(oracle)
    print(
        f"{len(data)} data positions, {oracle.inducing} inducing points, {len(curve)} points on U = {U_MID}", flush=True
    )
    runs = {}
    for design in args.designs:
        for seed in args.seeds:
            folder = args.out / design / f"seed-{seed}"
            if (folder / "summary.json").exists() and not args.force:
                summary = json.loads((folder / "summary.json").read_text())
                runs[(design, seed)] = (np.load(folder / "positions.npy"), summary)
                print(f"{design}, seed {seed}: kept ({folder}; --force replaces it)")
                continue
            env = make_env(args.horizon)
            shaping = dict(oracle=oracle, state_of=position, u_mid=U_MID, replace=True)
            if design == "vector-field":
                # Its largest per-step reward is |∇U|·|Δs| ≈ 0.15: scaled to about 1,
                # the state-intrinsic reward's size.
                env = VectorFieldShaping(env, k_align=1.25, k_rot=1.0, scale=10.0, **shaping)
            else:
                env = StateIntrinsicShaping(env, epsilon=UNSAFE_MARGIN, **shaping)
            start = time.time()
            actor = train(
                env, args.steps, seed, min(2000, args.steps // 4), max(1, args.steps // 10), f"{design} seed {seed}"
            )
            summary, p = evaluate(actor, oracle, curve, args.horizon, args.episodes, seed)
            summary.update(design=design, seed=seed, steps=args.steps, wall_s=time.time() - start, env=ENV_ID)
            tmp = folder.with_name(folder.name + ".partial")
            tmp.mkdir(parents=True, exist_ok=True)
            np.save(tmp / "positions.npy", p)
            (tmp / "summary.json").write_text(json.dumps(summary, indent=2))
            if folder.exists():
                for f in folder.iterdir():
                    f.unlink()
                folder.rmdir()
            os.replace(tmp, folder)
            runs[(design, seed)] = (p, summary)
            print(
                f"{design}, seed {seed}: coverage {summary['coverage']:.3f}, parking {summary['parking_index']:.3f}, "
                f"unsafe {summary['unsafe_rate']:.3f} ({summary['wall_s']:.0f} s)",
                flush=True,
            )
    args.out.mkdir(parents=True, exist_ok=True)
    figure(args.out / "visitation.png", data, curve, runs)
    print(f"wrote {args.out / 'visitation.png'}")


if __name__ == "__main__":
    main()
