"""Putting streams sampled at different rates onto one time base. ROS-free.

Two ways, each for a kind of signal:

- ``hold`` (zero-order hold, causal): each target time takes the last source sample at
  or before it. For commands and controller outputs (accelerator, direction, motor
  torque), which are piecewise constant between samples, and for anything an online
  node must reproduce without waiting for the next sample.
- ``interpolate`` (linear): for physical quantities sampled slower than they change
  smoothly (wheel speed, motor current). It looks one source sample ahead.
"""

from __future__ import annotations

import numpy as np


def check_times(t: np.ndarray, name: str = "t") -> np.ndarray:
    """``t`` as a 1-D float array; raises ValueError unless it is finite and strictly increasing."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} holds non-finite times")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError(f"{name} is not strictly increasing")
    return t


def sample_rate(t: np.ndarray) -> float:
    """Hz, from the median sample period of the time column ``t``."""
    t = check_times(t)
    if t.size < 2:
        raise ValueError("a rate needs at least two samples")
    return float(1.0 / np.median(np.diff(t)))


def hold(t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """``values`` (shape (n, ...)) sampled at ``t_src``, held onto ``t_dst``.

    Target times before the first source sample take the first sample."""
    t_src = check_times(t_src, "t_src")
    values = np.asarray(values, dtype=float)
    if values.shape[0] != t_src.size:
        raise ValueError(f"values has {values.shape[0]} samples, t_src {t_src.size}")
    index = np.searchsorted(t_src, np.asarray(t_dst, dtype=float), side="right") - 1
    return values[np.clip(index, 0, t_src.size - 1)]


def interpolate(t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """``values`` (shape (n,) or (n, k)) linearly interpolated onto ``t_dst``, held at the ends."""
    t_src = check_times(t_src, "t_src")
    values = np.asarray(values, dtype=float)
    if values.shape[0] != t_src.size:
        raise ValueError(f"values has {values.shape[0]} samples, t_src {t_src.size}")
    t_dst = np.asarray(t_dst, dtype=float)
    if values.ndim == 1:
        return np.interp(t_dst, t_src, values)
    flat = values.reshape(t_src.size, -1)
    out = np.stack([np.interp(t_dst, t_src, flat[:, k]) for k in range(flat.shape[1])], axis=1)
    return out.reshape((t_dst.size, *values.shape[1:]))


def resample(t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray, mode: str) -> np.ndarray:
    """``hold`` or ``interpolate`` by name (``"hold"`` or ``"linear"``)."""
    if mode == "hold":
        return hold(t_src, values, t_dst)
    if mode == "linear":
        return interpolate(t_src, values, t_dst)
    raise ValueError(f"unknown resampling mode {mode!r}: use 'hold' or 'linear'")
