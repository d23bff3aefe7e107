"""The paper's box world as a Gymnasium vector environment.

:class:`BoxWorld` steps ``num_envs`` environments of the Rust ``boxworld::Batch``
together: the same seed, configuration and actions give the same observations,
rewards and flags, bit for bit, as the Rust batch (the package's tests check the
trajectory fingerprints the Rust tests pin). It follows the
``gymnasium.vector.VectorEnv`` API with the **same-step** autoreset of Gymnasium 1.x:
when an episode ends, the returned observation is the next episode's first, and
the last one is in ``infos["final_obs"]`` (rows where ``infos["_final_obs"]``).
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from . import _native
from ._arrays import batch
from .oracle import GaussianBump, Oracle
from .shaping import Shaping, VectorField

__all__ = ["BoxWorld"]


class BoxWorld(gym.vector.VectorEnv):
    """``num_envs`` box worlds: state ``[0, 1]^d``, action ``[−a_max, a_max]^d``,
    ``s' = clip(s + a + noise)``, reward = task reward + the shaping ``r'``.

    ``config`` is the ``env`` section of a run's config (``docs/design.md`` lists
    its fields: ``dim``, ``task``, ``horizon``, ``start_lo``/``start_hi``,
    ``action_limit``, ``noise_std``, ``dynamics``, ``time_embedding``,
    ``rotation``, …); ``oracle`` defaults to the pure-exploration bump
    (centre 0.5, σ = 0.12) and ``shaping`` to the vector field around ``U = 0.5``
    rotating in the plane of the first two axes.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int = 16,
        *,
        config: dict | None = None,
        oracle: Oracle | None = None,
        shaping: Shaping | None = None,
        seed: int | None = None,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: expected a whole number >= 1, got {num_envs!r}")
        config = dict(config or {})
        dim = config.get("dim", 2)
        if oracle is None:
            oracle = GaussianBump([0.5] * dim if isinstance(dim, int) else [0.5, 0.5], 0.12)
        if not isinstance(oracle, Oracle):
            raise TypeError(f"oracle: expected a frontier.oracle.Oracle, got {type(oracle).__name__}")
        if shaping is None:
            # The plane of the first two axes: in 2-D the paper's W, in any d a rotation.
            shaping = VectorField(w=(0, 1), dim=oracle.dim)
        if not isinstance(shaping, Shaping):
            raise TypeError(f"shaping: expected a frontier.shaping.Shaping, got {type(shaping).__name__}")
        self._parts = (json.dumps(config), oracle, shaping, int(num_envs))
        self._native = self._make(_seed("seed", seed) if seed is not None else _fresh_seed())
        self.num_envs = int(num_envs)
        d, od, limit = self._native.dim, self._native.obs_dim, self._native.action_limit
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (od,), np.float32)
        self.single_action_space = gym.spaces.Box(-limit, limit, (d,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.oracle, self.shaping = oracle, shaping
        # The batch is made reset: the first `reset()` returns its observations.
        self._fresh = True

    def _make(self, seed: int) -> _native.NativeBoxWorld:
        config, oracle, shaping, n = self._parts
        return _native.NativeBoxWorld(config, oracle._native, shaping._native, n, seed)

    @property
    def config(self) -> dict:
        """The full configuration, defaults filled in."""
        return json.loads(self._native.config())

    @property
    def native(self) -> _native.NativeBoxWorld:
        """The Rust batch itself (every buffer, such as all final observations)."""
        return self._native

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts a new episode everywhere. ``seed`` restarts every random stream
        from it (environment ``k`` gets the Rust batch's stream ``(seed, k)``);
        without one the streams continue. ``options={"positions": (N, d) array}``
        starts the episodes there. The first reset of a world made with a ``seed``
        is the Rust batch's first state for that seed."""
        if seed is not None:
            self._native = self._make(_seed("seed", seed))
            obs = self._native.obs()
        elif self._fresh:
            obs = self._native.obs()
        else:
            obs = self._native.reset()
        self._fresh = False
        options = dict(options or {})
        positions = options.pop("positions", None)
        if options:
            raise ValueError(f"options: expected only the key 'positions', got {sorted(options)}")
        if positions is not None:
            p, _ = batch("options['positions']", positions, self._native.dim)
            obs = self._native.reset_to(p)
        return obs, {}

    def step(self, actions):
        """One step of every environment: ``(obs, rewards, terminated, truncated,
        infos)``. ``infos`` holds ``base_reward`` and ``shaping_reward`` (``(N,)``),
        ``final_obs`` with its mask ``_final_obs``, and ``episode`` (``r``, ``l``,
        ``base_return``, ``shaping_return``, ``unsafe``, ``in_band``, ``at_goal``)
        with its mask ``_episode`` for the episodes that just ended."""
        a, _ = batch("actions", actions, self._native.dim)
        obs, rewards, base, shaped, terminated, truncated = self._native.step(a)
        done = terminated | truncated
        infos = {"base_reward": base, "shaping_reward": shaped}
        if done.any():
            final_obs = self._native.final_obs()
            ended, base_return, shaping_return, length, unsafe, band, at_goal = self._native.episodes()
            infos.update(
                final_obs=final_obs,
                _final_obs=done,
                episode={
                    "r": base_return + shaping_return,
                    "l": length,
                    "base_return": base_return,
                    "shaping_return": shaping_return,
                    "unsafe": unsafe,
                    "in_band": band,
                    "at_goal": at_goal,
                },
                _episode=ended,
            )
        return obs, rewards, terminated, truncated, infos

    def positions(self) -> np.ndarray:
        """Every environment's state ``(N, d)``."""
        return self._native.positions()


def _seed(name: str, seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**64:
        raise ValueError(f"{name}: expected a whole number from 0 to 2**64 - 1, got {seed!r}")
    return int(seed)


def _fresh_seed() -> int:
    return int(np.random.SeedSequence().entropy % 2**64)
