"""The obstacle cells the driver steers around, grown by a clearance (re-exported by
:mod:`ssma_sim.driver`)."""

from __future__ import annotations

import math

import numpy as np


class ObstacleGrid:
    """Cells the vehicle must not drive into, grown by a clearance.

    ``blocked`` is a (rows = y, cols = x) boolean array; cell (0, 0) has its lower
    corner at ``origin`` (m, map frame), cells are ``resolution`` m square; the
    layout of a nav_msgs/OccupancyGrid. Outside the grid counts as free.
    """

    def __init__(self, blocked: np.ndarray, origin: tuple[float, float], resolution: float, clearance: float):
        blocked = np.asarray(blocked, dtype=bool)
        if blocked.ndim != 2:
            raise ValueError(f"obstacle grid must be 2-D, got shape {blocked.shape}")
        if not resolution > 0:
            raise ValueError(f"obstacle grid resolution must be > 0, got {resolution}")
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)
        # Grow each blocked cell by a disc of the clearance (cell centres within it).
        reach = int(math.ceil(clearance / resolution))
        grown = blocked.copy()
        rows, cols = blocked.shape
        for dy in range(-reach, reach + 1):
            for dx in range(-reach, reach + 1):
                if (dx == 0 and dy == 0) or math.hypot(dx, dy) * resolution > clearance:
                    continue
                src = blocked[max(0, -dy) : rows - max(0, dy), max(0, -dx) : cols - max(0, dx)]
                grown[max(0, dy) : rows - max(0, -dy), max(0, dx) : cols - max(0, -dx)] |= src
        self.grown = grown

    def blocked_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether each point (m, map frame) lies in a grown obstacle cell."""
        ix = np.floor((np.asarray(x) - self.origin[0]) / self.resolution).astype(int)
        iy = np.floor((np.asarray(y) - self.origin[1]) / self.resolution).astype(int)
        rows, cols = self.grown.shape
        inside = (ix >= 0) & (ix < cols) & (iy >= 0) & (iy < rows)
        out = np.zeros(ix.shape, dtype=bool)
        out[inside] = self.grown[iy[inside], ix[inside]]
        return out
