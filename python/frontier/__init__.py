"""frontier: vector-field reward shaping for safe frontier exploration.

A policy trained in a simulator should finish its task and, with spare time,
orbit the boundary of what the simulator knows — a level set ``U = U_mid`` of an
uncertainty oracle — without going deep into the unknown. This package holds the
project's Rust implementation for Python:

- :mod:`frontier.oracle` — uncertainty oracles ``U`` (Gaussian bumps, a Gaussian
  process fitted on a dataset, grids), batched ``U`` and ``∇U``;
- :mod:`frontier.shaping` — the vector-field reward and the baselines, batched;
- :class:`frontier.BoxWorld` — the paper's box world as a Gymnasium vector env;
- :mod:`frontier.gym` — wrappers that add the shaped reward to any Gymnasium
  environment (and :mod:`frontier.gym.vector` for vector envs).
"""

from . import gym, oracle, shaping
from ._native import __version__
from .boxworld import BoxWorld

__all__ = ["oracle", "shaping", "gym", "BoxWorld", "__version__"]
