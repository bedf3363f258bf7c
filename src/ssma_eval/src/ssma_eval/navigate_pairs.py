"""The navigation experiment's start-goal pairs, drawn from a world's ground truth (ROS-free).

A pair's start and goal lie on medium or high ground, ``clearance`` m from any obstacle cell
and ``margin`` m inside the world, on ground no steeper than ``max_slope_deg``; they are
``min_distance`` to ``max_distance`` m apart, and the straight line between them crosses at
least ``min_low_m`` m of low-mobility ground (so that going straight costs a No-Go risk), while
a way round it on medium and high ground exists (so that the goal is reachable at all). The
same ground truth and seed give the same pairs, so every arm of the experiment drives the same
ones.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

OBSTACLE = 100


@dataclasses.dataclass(frozen=True)
class PairConfig:
    pairs: int = 10  #: per world
    seed: int = 0
    min_distance: float = 40.0  #: m between start and goal
    max_distance: float = 60.0
    min_low_m: float = 3.0  #: m of low-mobility ground on the straight line
    margin: float = 8.0  #: m from the world's edge
    clearance: float = 2.0  #: m from an obstacle cell
    max_slope_deg: float = 8.0  #: at start and goal (the mounds' flanks are 36 deg)
    #: start and goal must be joined by medium or high ground no steeper than this (the TRACER X
    #: climbs ~21 deg) with `room` m to anything else (low ground, obstacles, steeper slopes: the
    #: wheels' reach from base_link is 0.55 m): a way round the mud exists, and no pair is
    #: impossible for every arm (mud stops the vehicle: getting through it is luck)
    max_climb_deg: float = 20.0
    room: float = 0.6
    attempts: int = 20000


@dataclasses.dataclass(frozen=True)
class Pair:
    start_x: float
    start_y: float
    start_yaw: float  #: rad, facing the goal
    goal_x: float
    goal_y: float
    low_m: float  #: m of low ground on the straight line

    @property
    def distance(self) -> float:
        return math.hypot(self.goal_x - self.start_x, self.goal_y - self.start_y)


def slope_deg(heights: np.ndarray, resolution: float) -> np.ndarray:
    """The ground's slope (deg) at each cell of a height grid."""
    gy, gx = np.gradient(heights.astype(np.float64), resolution)
    return np.degrees(np.arctan(np.hypot(gx, gy)))


def usable_cells(classes: np.ndarray, slope: np.ndarray | None, resolution: float, config: PairConfig) -> np.ndarray:
    """Boolean (ny, nx): where a start or a goal may be (``slope``: slope_deg, None unknown)."""
    ok = (classes == 1) | (classes == 2)
    free = (classes != OBSTACLE).astype(np.uint8)
    distance = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * resolution
    ok &= distance >= config.clearance
    margin = int(math.ceil(config.margin / resolution))
    ok[:margin, :] = ok[-margin:, :] = False
    ok[:, :margin] = ok[:, -margin:] = False
    if slope is not None:
        ok &= slope <= config.max_slope_deg
    return ok


def make_pairs(
    classes: np.ndarray,
    heights: np.ndarray | None,
    origin: tuple[float, float],
    resolution: float,
    config: PairConfig = PairConfig(),
) -> list[Pair]:
    """``config.pairs`` pairs (fewer when the world has no more); cell (iy, ix) is centred at
    origin + (ix, iy) * resolution, the ground truth's layout (GroundTruthMap)."""
    slope = None if heights is None else slope_deg(heights, resolution)
    ok = usable_cells(classes, slope, resolution, config)
    # Connected ground: medium or high, not steeper than max_climb_deg, room for the vehicle.
    passable = (classes == 1) | (classes == 2)
    if slope is not None:
        passable &= slope <= config.max_climb_deg
    room = cv2.distanceTransform(passable.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * resolution
    _, component = cv2.connectedComponents((room >= config.room).astype(np.uint8), connectivity=8)
    cells = np.argwhere(ok)
    if len(cells) == 0:
        return []
    rng = np.random.default_rng(config.seed)
    ny, nx = classes.shape
    pairs: list[Pair] = []
    step = resolution / 2
    for _ in range(config.attempts):
        if len(pairs) >= config.pairs:
            break
        (sy, sx), (gy, gx) = cells[rng.integers(len(cells))], cells[rng.integers(len(cells))]
        d = math.hypot(gx - sx, gy - sy) * resolution
        if not config.min_distance <= d <= config.max_distance:
            continue
        if component[sy, sx] == 0 or component[sy, sx] != component[gy, gx]:
            continue
        n = int(d / step) + 1
        t = np.linspace(0.0, 1.0, n)
        ix = np.clip(np.rint(sx + t * (gx - sx)).astype(int), 0, nx - 1)
        iy = np.clip(np.rint(sy + t * (gy - sy)).astype(int), 0, ny - 1)
        low_m = float(np.count_nonzero(classes[iy, ix] == 0)) * d / n
        if low_m < config.min_low_m:
            continue
        x0, y0 = origin[0] + sx * resolution, origin[1] + sy * resolution
        x1, y1 = origin[0] + gx * resolution, origin[1] + gy * resolution
        pairs.append(Pair(x0, y0, math.atan2(y1 - y0, x1 - x0), x1, y1, round(low_m, 2)))
    return pairs
