"""Shaped rewards ``r'(s, s')`` on batches of transitions.

- :class:`VectorField`: the vector-field reward ``r' = k_align·α(U)·⟨∇U, Δs⟩ +
  k_rot·β(U)·⟨W∇U, Δs⟩`` with ``α = tanh(U_mid − U)`` and ``β = 1 − |tanh(U − U_mid)|``,
  which pulls the agent onto the level set ``U = U_mid`` and pays it for moving along
  it; ``alignment="potential_difference"`` uses the exact ``−(Ψ(s') − Ψ(s))`` with
  ``Ψ = log cosh(U − U_mid)`` for the first term.
- :class:`StateIntrinsic`: ``U(s') − λ·1{U(s') > U_mid + ε}``, the baseline that
  rewards uncertainty directly (and parks).
- :class:`Pessimistic`: ``−λ·U(s')``, which keeps a policy inside the data.

``reward(oracle, states, next_states)`` takes ``(N, d)`` arrays (or one transition
of shape ``(d,)``) and returns ``(N,)``.
"""

from __future__ import annotations

import json

import numpy as np

from . import _native
from ._arrays import batch, real
from .oracle import Oracle

__all__ = ["Shaping", "VectorField", "StateIntrinsic", "Pessimistic"]


class Shaping:
    """A shaped reward for states of dimension :attr:`dim` (the base class)."""

    _native: _native.NativeShaping
    u_mid: float | None = None

    def __init__(self, config: dict, dim: int):
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or not 1 <= dim <= 8:
            raise ValueError(f"dim: expected a whole number from 1 to 8, got {dim!r}")
        self._native = _native.NativeShaping(json.dumps(config), int(dim))

    @property
    def dim(self) -> int:
        """The state's dimension."""
        return self._native.dim

    @property
    def config(self) -> dict:
        """The reward's configuration, as in a run's ``config.json``."""
        return json.loads(self._native.config())

    def _pair(self, oracle: Oracle, states, next_states):
        if not isinstance(oracle, Oracle):
            raise TypeError(f"oracle: expected a frontier.oracle.Oracle, got {type(oracle).__name__}")
        s, single = batch("states", states, self.dim)
        sn, _ = batch("next_states", next_states, self.dim)
        return s, sn, single

    def reward(self, oracle: Oracle, states, next_states):
        """``r'`` of each transition ``states[k] → next_states[k]`` (``(N,)``; one
        transition → a float)."""
        s, sn, single = self._pair(oracle, states, next_states)
        r = self._native.reward(oracle._native, s, sn)
        return float(r[0]) if single else r

    def terms(self, oracle: Oracle, states, next_states):
        """The reward's two terms, each ``(N,)``: for the vector field the alignment
        and the rotation term, for the state-intrinsic reward ``U(s')`` and the
        unsafe penalty; their sum is :meth:`reward`."""
        s, sn, single = self._pair(oracle, states, next_states)
        a, b = self._native.terms(oracle._native, s, sn)
        return (float(a[0]), float(b[0])) if single else (a, b)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config})"


def _w_config(w, dim: int):
    """The JSON of a rotation given as ``None`` (block-symplectic, the paper's
    ``[[0, 1], [−1, 0]]`` in 2-D), a plane ``(i, j)``, a ``(d, d)`` skew matrix or a
    configuration dict."""
    if w is None:
        return {"kind": "block_symplectic"}
    if isinstance(w, dict):
        return w
    if isinstance(w, tuple) and len(w) == 2 and all(isinstance(i, (int, np.integer)) for i in w):
        return {"kind": "plane", "i": int(w[0]), "j": int(w[1])}
    m = np.asarray(w, dtype=np.float64)
    if m.shape != (dim, dim):
        raise ValueError(
            f"w: expected None, a plane (i, j), a ({dim}, {dim}) skew matrix or a dict, got shape {m.shape}"
        )
    return {"kind": "matrix", "rows": m.tolist()}


class VectorField(Shaping):
    """The vector-field reward (the paper's Eq. 1) around the level ``u_mid``.

    ``w`` is the rotation: ``None`` for the block-symplectic matrix (in 2-D the
    paper's ``[[0, 1], [−1, 0]]``; counter-clockwise about a maximum of ``U``), a
    coordinate plane ``(i, j)``, a ``(d, d)`` skew-symmetric matrix, or a dict as
    in a run's config. ``reverse=True`` uses ``−W``.
    """

    def __init__(
        self,
        u_mid: float = 0.5,
        k_align: float = 1.0,
        k_rot: float = 1.0,
        w=None,
        *,
        dim: int = 2,
        reverse: bool = False,
        alignment: str = "gradient",
    ):
        if alignment not in ("gradient", "potential_difference"):
            raise ValueError(f'alignment: expected "gradient" or "potential_difference", got {alignment!r}')
        self.u_mid = real("u_mid", u_mid)
        config = {
            "kind": "vector_field",
            "u_mid": self.u_mid,
            "k_align": real("k_align", k_align),
            "k_rot": real("k_rot", k_rot),
            "w": _w_config(w, dim),
            "reverse": bool(reverse),
            "alignment": alignment,
        }
        super().__init__(config, dim)


class StateIntrinsic(Shaping):
    """``r' = U(s') − lambda_unsafe·1{U(s') > u_mid + epsilon}``: the baseline that
    rewards high uncertainty, with a penalty past the unsafe threshold."""

    def __init__(self, u_mid: float = 0.5, lambda_unsafe: float = 10.0, epsilon: float = 0.1, *, dim: int = 2):
        self.u_mid = real("u_mid", u_mid)
        config = {
            "kind": "state_intrinsic",
            "u_mid": self.u_mid,
            "lambda_unsafe": real("lambda_unsafe", lambda_unsafe),
            "epsilon": real("epsilon", epsilon),
        }
        super().__init__(config, dim)


class Pessimistic(Shaping):
    """``r' = −lam·U(s')``: the pessimistic penalty of offline model-based RL."""

    def __init__(self, lam: float = 1.0, *, dim: int = 2):
        super().__init__({"kind": "pessimistic", "lambda": real("lam", lam)}, dim)
