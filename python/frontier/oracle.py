"""Uncertainty oracles ``U(s)``: Gaussian bumps and their sums, a Gaussian process
fitted on a dataset's states, and 2-D tables of any of them.

Every oracle evaluates batches: ``value(states)`` takes an ``(N, d)`` array (or one
state of shape ``(d,)``) and returns ``U`` at each row; ``value_grad`` adds ``∇U``.
A ``float32`` C-contiguous input is read in place; anything else is converted once.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np

from . import _native
from ._arrays import batch, real

__all__ = ["Oracle", "GaussianBump", "BumpSum", "GaussianProcess", "Grid"]


class Oracle:
    """An uncertainty oracle ``U : [0, 1]^d → ℝ`` (the base of every oracle here)."""

    _native: _native.NativeOracle

    @property
    def dim(self) -> int:
        """The state's dimension ``d``."""
        return self._native.dim

    @property
    def scale(self) -> float:
        """``U``'s typical magnitude (a bump's amplitude, a process's prior std)."""
        return self._native.scale

    def value(self, states):
        """``U`` at each row of ``states`` (``(N, d)`` → ``(N,)``; one state → a float)."""
        s, single = batch("states", states, self.dim)
        u = self._native.value(s)
        return float(u[0]) if single else u

    def value_grad(self, states):
        """``(U, ∇U)`` at each row of ``states``: arrays ``(N,)`` and ``(N, d)``
        (one state: a float and a ``(d,)`` array)."""
        s, single = batch("states", states, self.dim)
        u, g = self._native.value_grad(s)
        return (float(u[0]), g[0]) if single else (u, g)

    def __call__(self, states):
        return self.value(states)

    def level_set(self, level: float, lo=(0.0, 0.0), hi=(1.0, 1.0), resolution: int = 256) -> list[np.ndarray]:
        """The curve ``U = level`` of a 2-D oracle inside the box ``[lo, hi]``, by
        marching squares with ``resolution`` cells per axis: one ``(K, 2)`` array per
        connected piece (a closed loop repeats its first point at the end)."""
        level = real("level", level)
        pieces = self._native.level_set(level, _pair("lo", lo), _pair("hi", hi), _count("resolution", resolution))
        return [np.vstack([p, p[:1]]) if closed and len(p) else p for p, closed in pieces]

    def check_level(self, u_mid: float, name: str = "u_mid") -> float:
        """``u_mid`` if the level set ``U = u_mid`` can exist, else a ``ValueError``
        naming ``name`` and the interval ``U`` lies in."""
        u_mid = real(name, u_mid)
        low, high, attained = self._native.bounds()
        if not low < u_mid < high:
            closing = "]" if attained else ")"
            raise ValueError(
                f"{name} = {u_mid} has no level set: every value of this oracle's U lies in ({low:g}, {high:g}{closing}"
            )
        return u_mid

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dim={self.dim})"


def _pair(name: str, x) -> tuple[float, float]:
    v = np.asarray(x, dtype=np.float64)
    if v.shape != (2,):
        raise ValueError(f"{name}: expected two numbers, got shape {v.shape}")
    return (real(f"{name}[0]", v[0]), real(f"{name}[1]", v[1]))


def _count(name: str, x) -> int:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 0:
        raise ValueError(f"{name}: expected a whole number >= 0, got {x!r}")
    return int(x)


class GaussianBump(Oracle):
    """``U(s) = A·exp(−‖s − c‖² / 2σ²)``: high inside one region around ``c``."""

    def __init__(self, center: Sequence[float], sigma: float, amplitude: float = 1.0):
        self.center = [real(f"center[{i}]", c) for i, c in enumerate(center)]
        self.sigma = real("sigma", sigma)
        self.amplitude = real("amplitude", amplitude)
        config = {"kind": "gaussian", "center": self.center, "sigma": self.sigma, "amplitude": self.amplitude}
        self._native = _native.NativeOracle.from_config(json.dumps(config))


class BumpSum(Oracle):
    """The sum of several :class:`GaussianBump` of one dimension."""

    def __init__(self, bumps: Sequence[GaussianBump]):
        bumps = list(bumps)
        for i, b in enumerate(bumps):
            if not isinstance(b, GaussianBump):
                raise TypeError(f"bumps[{i}]: expected a GaussianBump, got {type(b).__name__}")
        self.bumps = bumps
        config = {
            "kind": "sum_of_bumps",
            "bumps": [{"center": b.center, "sigma": b.sigma, "amplitude": b.amplitude} for b in bumps],
        }
        self._native = _native.NativeOracle.from_config(json.dumps(config))


class GaussianProcess(Oracle):
    """``U(s)``: the posterior standard deviation of a Gaussian process (RBF kernel)
    fitted on the states of a dataset — near ``noise_std``-level where the data
    are, ``prior_std`` far from them.

    ``states`` is ``(N, d)``, in the order visited; a state becomes an inducing
    point only where the posterior variance is still above ``min_variance`` of the
    prior's, up to ``max_inducing`` points (at most 512).
    """

    def __init__(
        self,
        states,
        length_scale: float = 0.08,
        prior_std: float = 1.0,
        noise_std: float = 0.05,
        max_inducing: int = 256,
        min_variance: float = 0.05,
    ):
        s, _ = batch("states", states)
        config = {
            "length_scale": real("length_scale", length_scale),
            "prior_std": real("prior_std", prior_std),
            "noise_std": real("noise_std", noise_std),
            "max_inducing": _count("max_inducing", max_inducing),
            "min_variance": real("min_variance", min_variance),
        }
        self._native = _native.NativeOracle.fit_gp(json.dumps(config), s)

    @property
    def inducing(self) -> int:
        """The number of inducing points kept."""
        return self._native.inducing


class Grid(Oracle):
    """A 2-D oracle tabulated on ``(cells[0] + 1) × (cells[1] + 1)`` points of the
    box ``[lo, hi]`` and read by bicubic (Catmull–Rom) interpolation: how a Gaussian
    process is handed to the box world, and fast to query."""

    def __init__(self, source: Oracle, lo=(0.0, 0.0), hi=(1.0, 1.0), cells=(128, 128)):
        if not isinstance(source, Oracle):
            raise TypeError(f"source: expected a frontier.oracle.Oracle, got {type(source).__name__}")
        c = np.asarray(cells)
        if c.shape != (2,):
            raise ValueError(f"cells: expected two whole numbers, got shape {c.shape}")
        cells_ = (_count("cells[0]", c[0].item()), _count("cells[1]", c[1].item()))
        self._native = _native.NativeOracle.grid(source._native, _pair("lo", lo), _pair("hi", hi), cells_)
