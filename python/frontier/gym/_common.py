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


def _level(oracle, u_mid):
    if not isinstance(oracle, Oracle):
        raise TypeError(f"oracle: expected a frontier.oracle.Oracle, got {type(oracle).__name__}")
    return oracle.check_level(u_mid)


class VectorFieldInit:
    """The constructor of both ``VectorFieldShaping`` wrappers (single and vector):
    the reward in the oracle's dimension, its level checked first."""

    def __init__(
        self,
        env,
        oracle: Oracle,
        state_of=None,
        u_mid: float = 0.5,
        k_align: float = 1.0,
        k_rot: float = 1.0,
        w=None,
        *,
        reverse: bool = False,
        alignment: str = "gradient",
        scale: float = 1.0,
        replace: bool = False,
    ):
        shaping = VectorField(
            _level(oracle, u_mid), k_align, k_rot, w, dim=oracle.dim, reverse=reverse, alignment=alignment
        )
        super().__init__(env, oracle, shaping, state_of, scale=scale, replace=replace)


class StateIntrinsicInit:
    """The constructor of both ``StateIntrinsicShaping`` wrappers."""

    def __init__(
        self,
        env,
        oracle: Oracle,
        state_of=None,
        u_mid: float = 0.5,
        lambda_unsafe: float = 10.0,
        epsilon: float = 0.1,
        *,
        scale: float = 1.0,
        replace: bool = False,
    ):
        shaping = StateIntrinsic(_level(oracle, u_mid), lambda_unsafe, epsilon, dim=oracle.dim)
        super().__init__(env, oracle, shaping, state_of, scale=scale, replace=replace)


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
