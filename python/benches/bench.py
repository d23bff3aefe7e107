"""Speed from Python: the package's batched reward and box world, against the
same work in plain numpy, measured in one process.

- reward: the vector-field reward of one Gaussian bump (σ = 0.12, U_mid = 0.5,
  W = [[0, 1], [−1, 0]]) over N transitions ``(s, s')``: ``U(s)``, ``∇U(s)`` and
  ``r'``; the numpy peer evaluates the same formula on an ``(N, 2)`` batch;
- step: one step of N box worlds (pure exploration, the vector-field reward,
  same-step autoreset), ``frontier.BoxWorld.step`` against the numpy step of
  ``crates/boxworld/benches/numpy_step.py``.

``cargo xtask bench python`` runs it after the Rust benchmarks of the same work and
prints the ratios. Prints one JSON object per measurement.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import pathlib
import time

import frontier
import numpy as np
from frontier.oracle import GaussianBump
from frontier.shaping import VectorField

F = np.float32
SIGMA, U_MID = 0.12, 0.5
ROOT = pathlib.Path(__file__).resolve().parents[2]


def rate(work, items: int, seconds: float) -> float:
    """Items per second of ``work()`` over at least ``seconds`` (after a warm-up)."""
    for _ in range(3):
        work()
    calls, start = 0, time.perf_counter()
    while True:
        for _ in range(5):
            work()
        calls += 5
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return items * calls / elapsed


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
    out = [
        {"what": "reward", "impl": "frontier", "n": n, "per_s": rate(lambda: reward.reward(bump, s, sn), n, seconds)},
        {"what": "reward", "impl": "numpy", "n": n, "per_s": rate(lambda: numpy_reward(s, sn), n, seconds)},
    ]
    env = frontier.BoxWorld(n, seed=0)
    env.reset()
    actions = rng.uniform(-0.1, 0.1, (n, 2)).astype(F)
    out.append({"what": "step", "impl": "frontier", "n": n, "per_s": rate(lambda: env.step(actions), n, seconds)})
    peer = numpy_step_module().Batch(n, 0)
    ax, ay = np.ascontiguousarray(actions[:, 0]), np.ascontiguousarray(actions[:, 1])
    out.append({"what": "step", "impl": "numpy", "n": n, "per_s": rate(lambda: peer.step(ax, ay), n, seconds)})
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
