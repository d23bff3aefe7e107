"""The box-world step of `benches/step.rs`, written in vectorized numpy: the peer
that `cargo xtask bench boxworld` measures in the same run.

Same work per environment and step: clip the action, Gaussian noise (sd 0.01),
walls, U and grad U at the new state (one Gaussian bump, sigma 0.12), the
vector-field shaping reward from the cached U and grad U of the current state,
the horizon (60) and same-step autoreset into [0.05, 0.2]^2. One float32 array
per coordinate (an (N, 2) array is ~10x slower, measured on the development machine).

Prints one JSON object per batch size: {"n": N, "steps_per_s": ...}.
"""

import argparse
import json
import time

import numpy as np

CENTER = (0.5, 0.5)
SIGMA = 0.12
U_MID = 0.5
HORIZON = 60
LIMIT = 0.1
NOISE = 0.01
F = np.float32


class Batch:
    def __init__(self, n, seed):
        self.rng = np.random.default_rng(seed)
        self.n = n
        self.x = self.rng.uniform(0.05, 0.2, n).astype(F)
        self.y = self.rng.uniform(0.05, 0.2, n).astype(F)
        self.t = np.zeros(n, np.int32)
        self.u, self.gx, self.gy = oracle(self.x, self.y)

    def step(self, ax, ay):
        n = self.n
        ax = np.clip(ax, -LIMIT, LIMIT)
        ay = np.clip(ay, -LIMIT, LIMIT)
        x1 = np.clip(self.x + ax + F(NOISE) * self.rng.standard_normal(n, dtype=F), 0, 1)
        y1 = np.clip(self.y + ay + F(NOISE) * self.rng.standard_normal(n, dtype=F), 0, 1)
        u1, gx1, gy1 = oracle(x1, y1)
        dx, dy = x1 - self.x, y1 - self.y
        th = np.tanh(self.u - F(U_MID))
        # alpha = tanh(U_mid - U), beta = 1 - |tanh(U - U_mid)|, W = [[0, 1], [-1, 0]]
        reward = -th * (self.gx * dx + self.gy * dy) + (1 - np.abs(th)) * (self.gy * dx - self.gx * dy)
        self.t += 1
        truncated = self.t >= HORIZON
        final_x, final_y = x1.copy(), y1.copy()
        done = np.flatnonzero(truncated)
        if done.size:
            x1[done] = self.rng.uniform(0.05, 0.2, done.size)
            y1[done] = self.rng.uniform(0.05, 0.2, done.size)
            u1[done], gx1[done], gy1[done] = oracle(x1[done], y1[done])
            self.t[done] = 0
        self.x, self.y, self.u, self.gx, self.gy = x1, y1, u1, gx1, gy1
        return reward, truncated, final_x, final_y


def oracle(x, y):
    rx, ry = x - F(CENTER[0]), y - F(CENTER[1])
    u = np.exp(-(rx * rx + ry * ry) * F(0.5 / SIGMA**2))
    m = -u * F(1.0 / SIGMA**2)
    return u, rx * m, ry * m


def measure(n, seconds):
    batch = Batch(n, 0)
    rng = np.random.default_rng(1)
    ax = rng.uniform(-0.1, 0.1, n).astype(F)
    ay = rng.uniform(-0.1, 0.1, n).astype(F)
    for _ in range(10):
        batch.step(ax, ay)
    steps, start = 0, time.perf_counter()
    while True:
        for _ in range(20):
            batch.step(ax, ay)
        steps += 20
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return n * steps / elapsed


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1,64,4096,65536")
    parser.add_argument("--seconds", type=float, default=2.0)
    args = parser.parse_args()
    for n in (int(s) for s in args.sizes.split(",")):
        print(json.dumps({"n": n, "steps_per_s": measure(n, args.seconds), "numpy": np.__version__}), flush=True)


if __name__ == "__main__":
    main()
