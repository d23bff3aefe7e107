"""Speed from Python: the package's batched reward and box world, against the
same work in plain numpy, measured in one process.

- reward: the vector-field reward of one Gaussian bump (σ = 0.12, U_mid = 0.5,
  W = [[0, 1], [−1, 0]]) over N transitions ``(s, s')``: ``U(s)``, ``∇U(s)`` and
  ``r'``; the numpy peer evaluates the same formula on an ``(N, 2)`` batch;
- step: one step of N box worlds (pure exploration, the vector-field reward,
  same-step autoreset), ``frontier.BoxWorld.step`` against the numpy step of
  ``crates/boxworld/benches/numpy_step.py``.

Each pair (ours and its numpy peer) is measured in turns, in the same stretches of
time, and each side's median over the turns is reported. ``cargo xtask bench
python`` runs it after the Rust benchmarks of the same work and prints the ratios. Prints one JSON object per measurement.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import pathlib
import statistics
import time

import frontier
import numpy as np
from frontier.oracle import GaussianBump
from frontier.shaping import VectorField

F = np.float32
SIGMA, U_MID = 0.12, 0.5
ROOT = pathlib.Path(__file__).resolve().parents[2]


def rates(works: dict, items: int, seconds: float, bursts: int = 12) -> dict:
    """Items per second of each of ``works`` (name to a callable), measured in
    turns: ``bursts`` rounds, each running every work for ``seconds / bursts``
    (after a warm-up), and the median of each work's rounds. Taking turns puts
    each work and its peer in the same stretches of time, so a change in the
    machine's speed during the run (frequency, a neighbour on a shared host)
    falls on both alike."""
    for work in works.values():
        for _ in range(3):
            work()
    per = {name: [] for name in works}
    for _ in range(bursts):
        for name, work in works.items():
            calls, start = 0, time.perf_counter()
            while True:
                work()
                calls += 1
                elapsed = time.perf_counter() - start
                if elapsed >= seconds / bursts:
                    break
            per[name].append(items * calls / elapsed)
    return {name: statistics.median(r) for name, r in per.items()}


def numpy_reward(s: np.ndarray, sn: np.ndarray) -> np.ndarray:
    """The vector-field reward of one bump, in numpy on ``(N, 2)`` arrays."""
    r = s - F(0.5)
    u = np.exp(-(r * r).sum(axis=1) * F(0.5 / SIGMA**2))
    g = r * (-u * F(1.0 / SIGMA**2))[:, None]
    d = sn - s
    th = np.tanh(u - F(U_MID))
    along = (g * d).sum(axis=1)
    rot = g[:, 1] * d[:, 0] - g[:, 0] * d[:, 1]
    return -th * along + (1 - np.abs(th)) * rot


def numpy_step_module():
    path = ROOT / "crates" / "boxworld" / "benches" / "numpy_step.py"
    spec = importlib.util.spec_from_file_location("numpy_step", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def measure(n: int, seconds: float) -> list[dict]:
    rng = np.random.default_rng(0)
    s = rng.uniform(0, 1, (n, 2)).astype(F)
    sn = (s + rng.uniform(-0.1, 0.1, (n, 2))).astype(F)
    bump, reward = GaussianBump([0.5, 0.5], SIGMA), VectorField(U_MID)
    ours = reward.reward(bump, s, sn)
    np.testing.assert_allclose(ours, numpy_reward(s, sn), rtol=1e-3, atol=1e-4)
    reward_rates = rates({"frontier": lambda: reward.reward(bump, s, sn), "numpy": lambda: numpy_reward(s, sn)}, n, 2 * seconds)
    out = [{"what": "reward", "impl": impl, "n": n, "per_s": r} for impl, r in reward_rates.items()]
    env = frontier.BoxWorld(n, seed=0)
    env.reset()
    actions = rng.uniform(-0.1, 0.1, (n, 2)).astype(F)
    peer = numpy_step_module().Batch(n, 0)
    ax, ay = np.ascontiguousarray(actions[:, 0]), np.ascontiguousarray(actions[:, 1])
    step_rates = rates({"frontier": lambda: env.step(actions), "numpy": lambda: peer.step(ax, ay)}, n, 2 * seconds)
    out += [{"what": "step", "impl": impl, "n": n, "per_s": r} for impl, r in step_rates.items()]
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="65536")
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args()
    for n in (int(x) for x in args.sizes.split(",")):
        for row in measure(n, args.seconds):
            print(json.dumps(dict(row, numpy=np.__version__)), flush=True)


if __name__ == "__main__":
    main()
