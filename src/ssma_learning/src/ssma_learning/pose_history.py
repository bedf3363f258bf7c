"""The pose history of the label projection (:mod:`ssma_learning.label_projection`): the
vehicle's poses of the last ``horizon`` s, interpolated at any time and densified along a
window (``PoseHistory``). ROS-free; re-exported by :mod:`ssma_learning.label_projection`.
"""

from __future__ import annotations

import math

import numpy as np


class PoseHistory:
    """Poses (t, x, y, yaw, and z, roll, pitch: 0 from a planar source) of the last ``horizon`` s
    (at most ``capacity`` of them), yaw unwrapped.

    Poses must come in time order; one older than the newest by more than ``tolerance``
    means the source restarted (a looped bag, a reset sim), and one farther from the newest
    than ``max_speed`` allows means the vehicle was moved (the simulator's driver teleports
    it to a new start), and one more than ``max_gap`` s after the newest means the poses
    stopped for a while (a recorder under load drops odometry for seconds; the vehicle
    drove on meanwhile): all empty the history, so that no path is interpolated across.
    """

    def __init__(
        self,
        horizon: float = 60.0,
        capacity: int = 20000,
        tolerance: float = 1e-6,
        max_speed: float = 10.0,
        max_gap: float = 0.5,
    ):
        if horizon <= 0 or capacity < 2 or max_speed <= 0 or max_gap <= 0:
            raise ValueError("horizon, max_speed and max_gap must be > 0, capacity >= 2")
        self.horizon, self.capacity, self.tolerance = float(horizon), int(capacity), float(tolerance)
        self.max_speed, self.max_gap = float(max_speed), float(max_gap)
        self._data = np.empty((2 * self.capacity, 7))  # rows [lo, hi) are live: contiguous slices, no copies
        self._lo = self._hi = 0
        self.resets = 0  #: times the history was emptied (time went back, a teleport, a gap)
        self.gaps = 0  #: of which for a gap longer than max_gap

    def __len__(self) -> int:
        return self._hi - self._lo

    @property
    def t_first(self) -> float | None:
        return float(self._data[self._lo, 0]) if len(self) else None

    @property
    def t_last(self) -> float | None:
        return float(self._data[self._hi - 1, 0]) if len(self) else None

    def clear(self) -> None:
        self._lo = self._hi = 0

    def add(
        self, t: float, x: float, y: float, yaw: float, z: float = 0.0, roll: float = 0.0, pitch: float = 0.0
    ) -> bool:
        """Appends a pose; False (ignored) for a non-finite one or a repeated stamp."""
        if not all(math.isfinite(v) for v in (t, x, y, yaw, z, roll, pitch)):
            return False
        if len(self):
            last = self._data[self._hi - 1]
            if t <= last[0] and t >= last[0] - self.tolerance:
                return False
            gap = bool(t - last[0] > self.max_gap)
            if t < last[0] or gap or math.hypot(x - last[1], y - last[2]) > self.max_speed * (t - last[0]) + 1e-3:
                self.clear()
                self.resets += 1
                self.gaps += int(gap)
            else:  # keep yaw continuous so that interpolation never goes the long way round
                yaw = last[3] + math.remainder(yaw - last[3], 2 * math.pi)
        if self._hi == len(self._data):
            n = len(self)
            self._data[:n] = self._data[self._lo : self._hi]
            self._lo, self._hi = 0, n
        self._data[self._hi] = (t, x, y, yaw, z, roll, pitch)
        self._hi += 1
        t_old = t - self.horizon
        while len(self) > 2 and (self._data[self._lo + 1, 0] <= t_old or len(self) > self.capacity):
            self._lo += 1
        return True

    def _live(self) -> np.ndarray:
        return self._data[self._lo : self._hi]

    def at(self, t: float, full: bool = False) -> tuple[float, ...] | None:
        """Pose (x, y, yaw) at ``t`` by linear interpolation, with ``full`` (x, y, yaw, z, roll,
        pitch); None outside the history."""
        d = self._live()
        if len(d) == 0 or t < d[0, 0] or t > d[-1, 0]:
            return None
        cols = range(1, 7 if full else 4)
        if len(d) == 1:
            return tuple(float(d[0, k]) for k in cols)
        return tuple(float(np.interp(t, d[:, 0], d[:, k])) for k in cols)

    def between(self, t0: float, t1: float, step: float) -> np.ndarray:
        """(k, 6) poses (x, y, yaw, z, roll, pitch) from ``t0`` to ``t1`` (clipped to the history),
        consecutive ones at most ``step`` m (and ``step`` rad of yaw) apart; empty when the
        interval misses the history."""
        d = self._live()
        if len(d) == 0:
            return np.zeros((0, 6))
        t0, t1 = max(t0, d[0, 0]), min(t1, d[-1, 0])
        if t1 < t0:
            return np.zeros((0, 6))
        inner = d[(d[:, 0] > t0) & (d[:, 0] < t1), 0]
        knots = np.concatenate([[t0], inner, [t1]]) if t1 > t0 else np.array([t0])
        pts = np.stack([np.interp(knots, d[:, 0], d[:, k]) for k in range(1, 7)], axis=1)
        if len(pts) < 2:
            return pts
        seg = np.maximum(np.hypot(*np.diff(pts[:, :2], axis=0).T), np.abs(np.diff(pts[:, 2])))
        n = np.maximum(1, np.ceil(seg / step).astype(int))  # sub-steps per segment
        frac = np.concatenate([np.arange(k) / k for k in n])
        start = np.repeat(np.arange(len(seg)), n)
        dense = pts[start] + frac[:, None] * (pts[start + 1] - pts[start])
        return np.vstack([dense, pts[-1:]])
