"""What the single and the vector wrappers share: building the reward and
reading states out of observations."""

from __future__ import annotations

import numpy as np

from .._arrays import batch
from ..oracle import Oracle
from ..shaping import Shaping, StateIntrinsic, VectorField


def checked(oracle, shaping, scale):
    """The oracle and reward, checked against each other, and the scale."""
    if not isinstance(oracle, Oracle):
        raise TypeError(f"oracle: expected a frontier.oracle.Oracle, got {type(oracle).__name__}")
    if not isinstance(shaping, Shaping):
        raise TypeError(f"shaping: expected a frontier.shaping.Shaping, got {type(shaping).__name__}")
    if shaping.dim != oracle.dim:
        raise ValueError(f"shaping: expected a reward of dimension {oracle.dim} (the oracle's), got {shaping.dim}")
    if shaping.u_mid is not None:
        oracle.check_level(shaping.u_mid)
    scale = float(scale)
    if not np.isfinite(scale):
        raise ValueError(f"scale: expected a finite number, got {scale}")
    return oracle, shaping, scale


def vector_field(oracle, u_mid, k_align, k_rot, w, reverse, alignment):
    """The vector-field reward in the oracle's dimension, its level checked first."""
    if not isinstance(oracle, Oracle):
        raise TypeError(f"oracle: expected a frontier.oracle.Oracle, got {type(oracle).__name__}")
    oracle.check_level(u_mid)
    return VectorField(u_mid, k_align, k_rot, w, dim=oracle.dim, reverse=reverse, alignment=alignment)


def state_intrinsic(oracle, u_mid, lambda_unsafe, epsilon):
    """The state-intrinsic reward in the oracle's dimension, its level checked first."""
    if not isinstance(oracle, Oracle):
        raise TypeError(f"oracle: expected a frontier.oracle.Oracle, got {type(oracle).__name__}")
    oracle.check_level(u_mid)
    return StateIntrinsic(u_mid, lambda_unsafe, epsilon, dim=oracle.dim)


def states(state_of, obs, d: int, n: int | None):
    """``state_of(obs)`` as float32 states: ``(d,)`` for one observation (``n`` is
    ``None``), ``(n, d)`` for a batch; the error names ``state_of``."""
    raw = obs if state_of is None else state_of(obs)
    s, single = batch("state_of(obs)", raw, d)
    if n is None:
        if not single:
            raise ValueError(f"state_of(obs): expected one state of shape ({d},), got shape {np.shape(raw)}")
        return s[0]
    if s.shape[0] != n:
        raise ValueError(f"state_of(obs): expected states of shape ({n}, {d}), got shape {np.shape(raw)}")
    return s
