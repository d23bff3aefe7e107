"""When did training first reach the bump? Read from a run's replay buffer.

A run's final checkpoint keeps every transition it trained on, in order
(`checkpoints/final/replay.safetensors`: the buffer never fills within the
budget). For each tenth of training this prints the share of the stored states
within `--within` of the oracle's bump centre and the mean reward of those
transitions. Far from the bump `U` and `∇U` are vanishingly small, so every
shaped reward is too: a run whose states never come near the centre never
sees the signal it is meant to learn from.

    python examples/python/replay_reach.py runs/surface-4d/*/seed-0

Needs numpy only (the file format is read here: an 8-byte header length, a JSON
header, then the raw little-endian tensors).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import struct
import sys

import numpy as np


def read_safetensors(path: pathlib.Path) -> dict[str, np.ndarray]:
    """Every float32 tensor of a safetensors file, flat."""
    data = path.read_bytes()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n])
    out = {}
    for name, meta in header.items():
        if name == "__metadata__":
            continue
        if meta["dtype"] != "F32":
            raise ValueError(f"{path}: tensor {name}: expected dtype F32, got {meta['dtype']}")
        start, end = meta["data_offsets"]
        out[name] = np.frombuffer(data[8 + n + start : 8 + n + end], dtype="<f4")
    return out


def reach(run: pathlib.Path, within: float, parts: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Per part of training (in order), the share of states within `within` of
    the bump centre and the mean reward."""
    final = run / "checkpoints" / "final"
    if not (final / "replay.json").is_file():
        raise ValueError(f"{run}: no final checkpoint with a replay buffer ({final}/replay.json): is the run finished?")
    config = json.loads((run / "config.json").read_text())
    oracle = config["oracle"]
    if oracle.get("kind") != "gaussian":
        raise ValueError(f"{run}/config.json: oracle.kind: expected gaussian (one bump), got {oracle.get('kind')}")
    centre = np.asarray(oracle["center"], dtype=np.float32)
    meta = json.loads((final / "replay.json").read_text())
    if meta["len"] != meta["head"]:
        raise ValueError(f"{final}/replay.json: the buffer wrapped round (len {meta['len']}, head {meta['head']})")
    replay = read_safetensors(final / "replay.safetensors")
    n = meta["len"]
    states = replay["obs"][: n * meta["obs_dim"]].reshape(n, meta["obs_dim"])[:, : centre.size]
    near = np.linalg.norm(states - centre, axis=1) < within
    rewards = replay["rewards"][:n]
    splits = np.array_split(np.arange(n), parts)
    return np.array([near[s].mean() for s in splits]), np.array([rewards[s].mean() for s in splits])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=pathlib.Path, help="run folders (with config.json and checkpoints/final)")
    parser.add_argument("--within", type=float, default=0.2, help="distance from the bump centre (default 0.2)")
    args = parser.parse_args(argv)
    if not args.within > 0:
        parser.error(f"--within: expected a positive distance, got {args.within}")
    for run in args.runs:
        try:
            near, rewards = reach(run, args.within)
        except ValueError as e:
            parser.error(str(e))
        print(f"{run}")
        print("  near the bump, by tenth of training: " + " ".join(f"{x:.2f}" for x in near))
        print("  mean reward, by tenth of training:   " + " ".join(f"{x:+.3f}" for x in rewards))
    return 0


if __name__ == "__main__":
    sys.exit(main())
