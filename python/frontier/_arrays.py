"""Argument checks shared by the modules: every array crosses into Rust as a
C-contiguous ``float32`` array (an array that already is one is passed as it is)."""

from __future__ import annotations

import numpy as np


def batch(name: str, x, d: int | None = None):
    """``x`` as an ``(N, d)`` float32 C-contiguous array, and whether it was one
    state (a 1-D input, returned as ``(1, d)``). The error names ``name``."""
    try:
        a = np.ascontiguousarray(x, dtype=np.float32)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name}: expected an array of numbers, got {type(x).__name__} ({e})") from None
    single = a.ndim == 1
    if single:
        a = a.reshape(1, -1)
    if a.ndim != 2:
        raise ValueError(f"{name}: expected an array of shape (N, d) or (d,), got shape {a.shape}")
    if d is not None and a.shape[1] != d:
        want = f"({d},)" if single else f"(N, {d})"
        raise ValueError(f"{name}: expected an array of shape {want}, got shape {np.shape(x)}")
    return a, single


def real(name: str, x) -> float:
    """``x`` as a finite float; the error names ``name``."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a number, got {type(x).__name__}") from None
    if not np.isfinite(v):
        raise ValueError(f"{name}: expected a finite number, got {v}")
    return v
