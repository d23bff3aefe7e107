"""Gymnasium wrappers that add a shaped reward ``r'(s, s')`` to any environment.

The oracle ``U`` lives on a *state* of your choosing: ``state_of`` maps an
observation to it (for ``PointMaze``: ``lambda o: o["observation"][:2]``, the ball's
position). Each step the wrapper evaluates ``r'`` on the transition between the
states of the previous and the new observation and returns
``reward + scale·r'`` (``replace=True``: ``scale·r'`` alone), with both parts in
``info["base_reward"]`` and ``info["shaping_reward"]``.

For vector environments use :mod:`frontier.gym.vector`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from ..oracle import Oracle
from ..shaping import Shaping
from . import vector
from ._common import StateIntrinsicInit, VectorFieldInit, checked, states

__all__ = ["ShapedReward", "VectorFieldShaping", "StateIntrinsicShaping", "vector"]


class ShapedReward(gym.Wrapper):
    """Adds ``scale·r'`` of ``shaping`` under ``oracle`` to ``env``'s reward."""

    def __init__(
        self,
        env: gym.Env,
        oracle: Oracle,
        shaping: Shaping,
        state_of: Callable[[Any], Any] | None = None,
        *,
        scale: float = 1.0,
        replace: bool = False,
    ):
        super().__init__(env)
        self.oracle, self.shaping, self.scale = checked(oracle, shaping, scale)
        self.state_of, self.replace = state_of, bool(replace)
        self._state = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._state = states(self.state_of, obs, self.oracle.dim, None)
        return obs, info

    def step(self, action):
        if self._state is None:
            raise RuntimeError("step() before reset(): call reset() first")
        obs, reward, terminated, truncated, info = self.env.step(action)
        state = states(self.state_of, obs, self.oracle.dim, None)
        shaped = self.shaping.reward(self.oracle, self._state, state)
        self._state = state
        info = dict(info, base_reward=reward, shaping_reward=shaped)
        total = self.scale * shaped + (0.0 if self.replace else float(reward))
        return obs, total, terminated, truncated, info


class VectorFieldShaping(VectorFieldInit, ShapedReward):
    """The vector-field reward around ``U = u_mid`` (the paper's Eq. 1) added to
    ``env``: it pulls the agent onto the level set and pays it for moving along it.
    ``w``, ``reverse`` and ``alignment`` as in :class:`frontier.shaping.VectorField`.
    A ``u_mid`` the oracle never reaches is refused."""


class StateIntrinsicShaping(StateIntrinsicInit, ShapedReward):
    """The state-intrinsic baseline ``U(s') − lambda_unsafe·1{U(s') > u_mid + epsilon}``
    added to ``env``."""
