"""The wrappers of :mod:`frontier.gym` for Gymnasium vector environments.

``state_of`` maps a *batch* of observations to ``(N, d)`` states. Both autoreset
modes that step on their own are handled: with ``SAME_STEP`` the transition into
a reset ends at ``infos["final_obs"]``; with ``NEXT_STEP`` (Gymnasium's default)
the step that only resets an environment gets no shaping. Rewards are computed
for the whole batch at once, in Rust.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import concatenate, create_empty_array

from ..oracle import Oracle
from ..shaping import Shaping
from ._common import StateIntrinsicInit, VectorFieldInit, checked, states

__all__ = ["ShapedReward", "VectorFieldShaping", "StateIntrinsicShaping"]


class ShapedReward(gym.vector.VectorWrapper):
    """Adds ``scale·r'`` of ``shaping`` under ``oracle`` to every reward of ``env``."""

    def __init__(
        self,
        env: gym.vector.VectorEnv,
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
        mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if mode not in (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP):
            raise ValueError(f"env: expected a vector env that resets itself (SAME_STEP or NEXT_STEP), got {mode}")
        self.autoreset_mode = mode
        self._state = None
        self._resetting = np.zeros(env.num_envs, dtype=bool)

    def _states(self, obs):
        return states(self.state_of, obs, self.oracle.dim, self.num_envs)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._state = self._states(obs)
        self._resetting[:] = False
        return obs, info

    def _final_states(self, obs, infos, done):
        """The states the transitions end in: the final observation's where an
        episode ended this step (same-step autoreset), the returned one elsewhere."""
        state = self._states(obs)
        if self.autoreset_mode != AutoresetMode.SAME_STEP or not done.any():
            return state, state
        final = infos.get("final_obs")
        if final is None:
            raise ValueError("env: an episode ended but the env's infos have no 'final_obs' (same-step autoreset)")
        final = np.asarray(final) if not isinstance(final, dict) else final
        if isinstance(final, np.ndarray) and final.dtype != object:
            ends = self._states(np.where(done.reshape((-1,) + (1,) * (final.ndim - 1)), final, obs))
        else:
            # One observation per environment (an object array, as Gymnasium's own
            # vector envs hold them): the returned one where no episode ended.
            single = self.env.single_observation_space
            rows = [final[i] if done[i] else _row(single, obs, i) for i in range(self.num_envs)]
            ends = self._states(concatenate(single, rows, create_empty_array(single, self.num_envs)))
        return ends, state

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("step() before reset(): call reset() first")
        obs, rewards, terminated, truncated, infos = self.env.step(actions)
        done = np.asarray(terminated) | np.asarray(truncated)
        ends, starts = self._final_states(obs, infos, done)
        shaped = self.shaping.reward(self.oracle, self._state, ends).astype(np.float64)
        # Under next-step autoreset this step only reset these environments.
        shaped[self._resetting] = 0.0
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._resetting = done.copy()
        self._state = starts
        base = np.asarray(rewards, dtype=np.float64)
        infos = dict(infos, base_reward=base, shaping_reward=shaped)
        total = self.scale * shaped + (0.0 if self.replace else base)
        return obs, total, terminated, truncated, infos


def _row(space, obs, i):
    """Environment ``i``'s observation out of a batched one (dicts and tuples too)."""
    if isinstance(space, gym.spaces.Dict):
        return {k: _row(space[k], obs[k], i) for k in space.spaces}
    if isinstance(space, gym.spaces.Tuple):
        return tuple(_row(s, o, i) for s, o in zip(space.spaces, obs))
    return obs[i]


class VectorFieldShaping(VectorFieldInit, ShapedReward):
    """The vector-field reward around ``U = u_mid`` added to a vector env (see
    :class:`frontier.gym.VectorFieldShaping`)."""


class StateIntrinsicShaping(StateIntrinsicInit, ShapedReward):
    """The state-intrinsic baseline added to a vector env (see
    :class:`frontier.gym.StateIntrinsicShaping`)."""
