"""Self-supervised BEV labels: the proprioceptive estimates painted back into earlier camera frames. ROS-free.

The camera looks 2.65 m and more ahead; the LSTM only knows the terrain once the wheels
are on it (the paper's Fig. 16, "speed-dependent delay"). So a BEV frame taken at t
with the vehicle at pose P(t) waits: every later estimate, a window [t' - w, t'] with
its label, paints the vehicle's footprint (TRACER X: 1.30 m x 0.77 m, centred on
base_link) at the poses the vehicle had during that window, expressed in the frame-t
grid (``BevConfig``). The delay is whatever the driving made it: the pose history says
when the vehicle got there. Pixels never driven over stay ``IGNORE`` and add nothing to
the loss (eq. 23).

Choices (the paper leaves them open):

- Poses come from a ``PoseHistory`` fed by any pose source (TF map -> base_link on the
  robot: ground truth now, visual odometry later). Along a window, poses are
  interpolated at most ``pose_step`` apart, so the painted area is the swept footprint.
- Where the labels go in the frame (``camera_rays``, default on, when the caller gives
  the camera): the BEV warps the image as if the ground were flat in the frame's
  base_link, so on a tilted vehicle or before a slope a cell shows the terrain where its
  camera ray meets it, not the place under its flat point. With the 6-DoF poses (z,
  roll, pitch too) the footprint at a later pose lies on that pose's ground plane, and a
  cell is painted when its ray meets that plane inside the footprint: the labels land
  where the camera saw the ground the wheels then felt. No terrain model is needed, only
  the poses the vehicle had on it. With level poses at one height this is the planar
  projection exactly.
- Conflicts: every estimate casts one vote for its label on each cell its swept
  footprint covers. A cell's label is the class with the most votes when that class
  holds more than ``min_share`` of them (0.5: a plain majority); otherwise (e.g. a tie
  at a border, where overlapping windows disagree) it stays IGNORE. A window that ends
  in mud still says "medium" while most of it was on gravel, so a majority paints some
  mud "medium": on scenario run 11's 10-minute drive the labels agreed with the ground
  truth on 96.0 % of their pixels, and 66 % of the low ground driven over was labeled
  low. ``min_share`` 0.8 leaves the disputed band at each border unlabeled: 98.8 % and
  84 %, for 6 % fewer labeled pixels; yet the head trained on it (``ssma train-ssl
  --min-share 0.8``) was no better on the validation worlds: weak-mask mean recall
  +0.55, -0.17 and -0.46 points on the drives of runs 11, 10 and of other seeds (22):
  the borders it no longer sees cost as much as the noise it is spared. Estimates less
  confident than ``min_confidence`` cast no vote.
- A stopped vehicle paints its footprint under itself, which in the frames it takes
  while standing is behind the grid's first row (x_min 2.65 m > half a footprint): it
  labels nothing ahead. Frames taken earlier, from behind, do receive its labels,
  which is how a No-Go (stuck) window teaches "low".
- Retiring: a pending frame is complete once the vehicle has painted it and then left
  the grid (all poses since the start of the newest window are outside the grid grown
  by the footprint's half-diagonal), or at ``max_delay`` s after it was taken (a
  vehicle that turns away never reaches the view), or when more than ``max_pending``
  frames wait (the oldest goes). Retired frames with labels go to the training buffer;
  cells outside the camera's view (``valid`` false) are IGNORE there too.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Any

import numpy as np

from ssma_learning.bev import BevConfig
from ssma_learning.bev_labels import IGNORE
from ssma_learning.vehicle import VEHICLE


@dataclasses.dataclass(frozen=True)
class ProjectionConfig:
    """How estimates become BEV labels (defaults here; learning.yaml may override)."""

    footprint_length: float = VEHICLE.length  #: m along x, centred on base_link (config/vehicle.yaml)
    footprint_width: float = VEHICLE.width  #: m along y
    pose_step: float = 0.04  #: m, poses along a window are at most this far apart (half a BEV cell)
    window_fraction: float = 1.0  #: share of each window painted, ending at the window's end
    min_share: float = 0.5  #: a cell's winning class needs more than this share of its votes
    min_confidence: float = 0.0  #: estimates whose top probability is lower paint nothing
    camera_rays: bool = True  #: paint where the camera's rays meet the footprints (6-DoF poses), else planar
    max_delay: float = 40.0  #: s after a frame's stamp at which it is retired in any case (0.35 m/s over the grid)
    max_pending: int = 256  #: frames waiting for labels at most (the oldest is retired first)
    num_classes: int = 3

    def __post_init__(self):
        if self.footprint_length <= 0 or self.footprint_width <= 0 or self.pose_step <= 0:
            raise ValueError("footprint_length, footprint_width and pose_step must be > 0")
        if not 0 < self.window_fraction <= 1 or not 0 <= self.min_share < 1:
            raise ValueError("window_fraction must be in (0, 1] and min_share in [0, 1)")
        if not 0 <= self.min_confidence < 1:
            raise ValueError(f"min_confidence must be in [0, 1), not {self.min_confidence}")
        if self.max_delay <= 0 or self.max_pending < 1 or self.num_classes < 2:
            raise ValueError("max_delay must be > 0, max_pending >= 1, num_classes >= 2")


def euler_of(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a unit quaternion (REP 103: R = Rz(yaw) Ry(pitch) Rx(roll))."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return roll, pitch, math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """3x3 rotation of a unit quaternion."""
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotations(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations Rz(yaw) Ry(pitch) Rx(roll) of (k,) angles."""
    cr, sr, cp, sp, cy, sy = (f(np.asarray(a, float)) for a in (roll, pitch, yaw) for f in (np.cos, np.sin))
    return np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
            np.stack([-sp, cp * sr, cp * cr], -1),
        ],
        -2,
    )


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


def to_frame(frame_pose: tuple[float, float, float], poses: np.ndarray) -> np.ndarray:
    """(k, 3) map poses expressed in the base_link of ``frame_pose`` (x, y, yaw)."""
    fx, fy, fyaw = frame_pose
    c, s = math.cos(fyaw), math.sin(fyaw)
    dx, dy = poses[:, 0] - fx, poses[:, 1] - fy
    return np.stack([c * dx + s * dy, -s * dx + c * dy, poses[:, 2] - fyaw], axis=1)


def footprint_cells(
    bev: BevConfig, local_poses: np.ndarray, length: float, width: float
) -> tuple[tuple[slice, slice], np.ndarray] | None:
    """Cells whose centre lies under the footprint (``length`` x ``width``, centred on base_link)
    at any of ``local_poses`` (k, 3, in the frame's base_link): (rows, cols) slices of the
    bounding box and a bool mask over it, or None when no cell is covered."""
    if len(local_poses) == 0:
        return None
    a, b = 0.5 * length, 0.5 * width
    reach = math.hypot(a, b)
    xs, ys = local_poses[:, 0], local_poses[:, 1]
    r_lo, c_lo = bev.cell_of(xs.max() + reach, ys.max() + reach)
    r_hi, c_hi = bev.cell_of(xs.min() - reach, ys.min() - reach)
    r0, c0 = max(0, int(math.floor(r_lo))), max(0, int(math.floor(c_lo)))
    r1, c1 = min(bev.rows, int(math.ceil(r_hi)) + 1), min(bev.cols, int(math.ceil(c_hi)) + 1)
    if r0 >= r1 or c0 >= c1:
        return None
    cx = bev.x_max - (np.arange(r0, r1) + 0.5) * bev.resolution
    cy = bev.y_max - (np.arange(c0, c1) + 0.5) * bev.resolution
    # Only the poses whose footprint can reach the box: a long window mostly lies off the grid.
    near = (xs + reach >= cx[-1]) & (xs - reach <= cx[0]) & (ys + reach >= cy[-1]) & (ys - reach <= cy[0])
    p = local_poses[near]
    if len(p) == 0:
        return None
    ddx = cx[None, :, None] - p[:, 0, None, None]  # (k, R, 1)
    ddy = cy[None, None, :] - p[:, 1, None, None]  # (k, 1, C)
    c, s = np.cos(p[:, 2])[:, None, None], np.sin(p[:, 2])[:, None, None]
    inside = (np.abs(c * ddx + s * ddy) <= a) & (np.abs(-s * ddx + c * ddy) <= b)
    covered = inside.any(axis=0)
    if not covered.any():
        return None
    return (slice(r0, r1), slice(c0, c1)), covered


@dataclasses.dataclass(frozen=True)
class FrameRays:
    """Where a frame's BEV cells look: the camera's origin in the map and, per cell, the ray's
    direction through the cell's flat point (``ground_z`` in the frame's base_link)."""

    origin: np.ndarray  #: (3,) map
    directions: np.ndarray  #: (rows, cols, 3) map
    base: np.ndarray  #: 4x4 pose of the frame's base_link in the map
    camera: np.ndarray  #: (3,) the camera's origin in base_link
    ground_z: float

    @classmethod
    def of(cls, bev: BevConfig, pose: tuple, camera: np.ndarray, ground_z: float) -> FrameRays:
        """``pose``: (x, y, yaw, z, roll, pitch) of base_link in the map at the frame."""
        x, y, yaw, z, roll, pitch = pose
        base = np.eye(4)
        base[:3, :3] = rotations(np.array([roll]), np.array([pitch]), np.array([yaw]))[0]
        base[:3, 3] = (x, y, z)
        camera = np.asarray(camera, float).reshape(3)
        bx, by = bev.cell_centres()
        flat = np.stack([bx, by, np.full(bx.shape, float(ground_z))], -1) @ base[:3, :3].T + base[:3, 3]
        origin = base[:3, :3] @ camera + base[:3, 3]
        return cls(origin, (flat - origin).astype(np.float32), base, camera, float(ground_z))


def footprint_cells_seen(
    bev: BevConfig, rays: FrameRays, poses: np.ndarray, length: float, width: float
) -> tuple[tuple[slice, slice], np.ndarray] | None:
    """Cells of the frame whose camera ray meets the footprint at any of ``poses`` ((k, 6) map
    poses x, y, yaw, z, roll, pitch): the footprint lies on its pose's ground plane (z =
    ``rays.ground_z`` in that base_link). Returns (rows, cols) slices of the bounding box and
    a bool mask over it, or None when no cell sees it."""
    a, b, g = 0.5 * length, 0.5 * width, rays.ground_z
    # Cheap first: drop the poses far from the grid in the plane (the camera shifts a footprint
    # by a fraction of its distance: a footprint 0.3 m below the flat ground shows at 0.76 of it).
    reach = math.hypot(a, b)
    base = rays.base
    dx, dy = poses[:, 0] - base[0, 3], poses[:, 1] - base[1, 3]
    lx, ly = base[0, 0] * dx + base[1, 0] * dy, base[0, 1] * dx + base[1, 1] * dy
    poses = poses[(lx > bev.x_min - reach - 2.0) & (lx < 2 * bev.x_max + reach) & (np.abs(ly) < 2 * bev.y_max + reach)]
    if len(poses) == 0:
        return None
    R = rotations(poses[:, 4], poses[:, 5], poses[:, 2])  # (k, 3, 3)
    p = poses[:, [0, 1, 3]]
    # The box: the footprints' corners carried along their rays onto the frame's flat ground.
    corners = np.array([[a, b, g], [a, -b, g], [-a, b, g], [-a, -b, g]])
    q = p[:, None, :] + corners @ R.transpose(0, 2, 1)  # (k, 4, 3) map
    qb = (q - rays.base[:3, 3]) @ rays.base[:3, :3]  # in the frame's base_link
    ob = rays.camera
    drop = qb[..., 2] - ob[2]
    seen = np.all(drop < -1e-6, axis=1)  # a footprint level with the camera or above it: no flat cell
    if not seen.any():
        return None
    s = (g - ob[2]) / drop[seen]
    fx, fy = ob[0] + s * (qb[seen][..., 0] - ob[0]), ob[1] + s * (qb[seen][..., 1] - ob[1])
    r_lo, c_lo = bev.cell_of(fx.max(axis=1), fy.max(axis=1))
    r_hi, c_hi = bev.cell_of(fx.min(axis=1), fy.min(axis=1))
    near = (r_hi >= -1) & (r_lo <= bev.rows) & (c_hi >= -1) & (c_lo <= bev.cols)
    if not near.any():
        return None
    r0, c0 = max(0, int(math.floor(r_lo[near].min()))), max(0, int(math.floor(c_lo[near].min())))
    r1 = min(bev.rows, int(math.ceil(r_hi[near].max())) + 1)
    c1 = min(bev.cols, int(math.ceil(c_hi[near].max())) + 1)
    if r0 >= r1 or c0 >= c1:
        return None
    R, p = R[seen][near], p[seen][near]
    d = rays.directions[r0:r1, c0:c1].reshape(-1, 3)  # (m, 3) float32
    u, v, n = R[:, :, 0], R[:, :, 1], R[:, :, 2]  # the footprints' axes and normals, (k, 3)
    oc = rays.origin - (p + g * n)  # camera minus the footprints' centres
    k = len(R)
    axes = np.concatenate([u, v, n])  # (3k, 3)
    proj = axes.astype(np.float32) @ d.T  # (3k, m): the rays' directions along each footprint's axes
    offset = np.einsum("kc,kc->k", axes, np.concatenate([oc, oc, oc])).astype(np.float32)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -offset[2 * k :] / proj[2 * k :]  # the ray meets the footprint's plane at o + s d
    along = offset[:k] + s * proj[:k]
    across = offset[k : 2 * k] + s * proj[k : 2 * k]
    covered = ((s > 0) & (np.abs(along) <= a) & (np.abs(across) <= b)).any(axis=0).reshape(r1 - r0, c1 - c0)
    if not covered.any():
        return None
    return (slice(r0, r1), slice(c0, c1)), covered


def footprint_points(
    pose: tuple[float, float, float], length: float = VEHICLE.length, width: float = VEHICLE.width, step: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Map (x, y) of a grid of points ``step`` apart covering the footprint at ``pose``."""
    u = np.arange(-0.5 * length + 0.5 * step, 0.5 * length, step)
    v = np.arange(-0.5 * width + 0.5 * step, 0.5 * width, step)
    bx, by = np.meshgrid(u, v, indexing="ij")
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return (x + c * bx - s * by).ravel(), (y + s * bx + c * by).ravel()


def mask_from_votes(votes: np.ndarray, min_share: float, valid: np.ndarray | None = None) -> np.ndarray:
    """(rows, cols) uint8 labels of (rows, cols, C) vote counts: the majority class where it holds
    more than ``min_share`` of a cell's votes, IGNORE elsewhere (no votes, ties, outside ``valid``)."""
    total = votes.sum(axis=-1)
    best = votes.argmax(axis=-1)
    top = np.take_along_axis(votes, best[..., None], axis=-1)[..., 0]
    ok = (total > 0) & (top > min_share * total)
    if min_share < 0.5:  # a tie is never a label, however low the share asked for
        second = np.sort(votes, axis=-1)[..., -2]
        ok &= top > second
    if valid is not None:
        ok &= valid
    return np.where(ok, best, IGNORE).astype(np.uint8)


@dataclasses.dataclass
class PendingFrame:
    stamp: float
    pose: tuple[float, float, float]  #: map (x, y, yaw) at ``stamp``
    votes: np.ndarray  #: (rows, cols, C) uint16 vote counts
    valid: np.ndarray | None  #: (rows, cols) inside the camera's view, or None (all)
    payload: Any  #: what the caller wants back (the BEV image)
    painted: bool = False
    rays: FrameRays | None = None  #: where its cells look (6-DoF labels), or None: planar


@dataclasses.dataclass
class LabeledFrame:
    stamp: float
    pose: tuple[float, float, float]
    mask: np.ndarray  #: (rows, cols) uint8, IGNORE where never driven over
    payload: Any
    votes: int  #: votes cast into the frame (all cells)
    reason: str  #: why it was retired: "left", "delay", "pending" or "flush"
    rays: FrameRays | None = None  #: where its cells looked, when labeled along the camera's rays


class FrameLabeler:
    """Holds BEV frames until the vehicle has driven over their view; paints estimates into them.

    Feed poses into ``poses`` (the same object), frames with ``add_frame`` and estimates
    with ``add_estimate`` in time order; both return the frames that became complete.
    """

    def __init__(self, bev: BevConfig, poses: PoseHistory, config: ProjectionConfig | None = None):
        self.bev, self.poses = bev, poses
        self.config = config or ProjectionConfig()
        self.pending: collections.deque[PendingFrame] = collections.deque()
        self.stats = {"frames": 0, "no_pose": 0, "labeled": 0, "unlabeled": 0, "estimates": 0, "skipped": 0}
        self._last_window_start: float | None = None
        cfg = self.config
        reach = math.hypot(0.5 * cfg.footprint_length, 0.5 * cfg.footprint_width)
        self._area = (bev.x_min - reach, bev.x_max + reach, bev.y_max + reach)  # grid grown by the footprint

    def add_frame(
        self,
        stamp: float,
        payload: Any = None,
        valid: np.ndarray | None = None,
        pose=None,
        camera: tuple[np.ndarray, float] | None = None,
    ) -> list[LabeledFrame]:
        """Queues a frame taken at ``stamp`` (planar pose (x, y, yaw) from the history unless given).
        A frame whose pose is unknown is dropped (counted in stats["no_pose"]). ``camera``: the
        camera's origin in base_link and the flat ground's z there, for labels that follow its
        rays (``camera_rays``); without it the frame is labeled planar."""
        pose = pose if pose is not None else self.poses.at(stamp)
        if pose is None:
            self.stats["no_pose"] += 1
            return []
        rays = None
        if camera is not None and self.config.camera_rays:
            full = self.poses.at(stamp, full=True)
            if full is not None:
                rays = FrameRays.of(self.bev, (*map(float, pose[:3]), *full[3:]), camera[0], camera[1])
        shape = (self.bev.rows, self.bev.cols, self.config.num_classes)
        self.pending.append(
            PendingFrame(
                float(stamp), tuple(map(float, pose[:3])), np.zeros(shape, np.uint16), valid, payload, rays=rays
            )
        )
        self.stats["frames"] += 1
        return self._retire(stamp)

    def add_estimate(
        self, window_start: float, window_end: float, label: int, probabilities: np.ndarray | None = None
    ) -> list[LabeledFrame]:
        """Paints one estimate (its window and label) into every pending frame taken before the window's end."""
        cfg = self.config
        self.stats["estimates"] += 1
        if not 0 <= int(label) < cfg.num_classes or (
            probabilities is not None and float(np.max(probabilities)) < cfg.min_confidence
        ):
            self.stats["skipped"] += 1
            return self._retire(window_end)
        start = window_end - cfg.window_fraction * (window_end - window_start)
        path = self.poses.between(start, window_end, cfg.pose_step)
        self._last_window_start = start
        if len(path):
            for frame in self.pending:
                if frame.stamp > window_end:
                    break  # the vehicle was behind those frames' views
                if frame.rays is not None:
                    cells = footprint_cells_seen(self.bev, frame.rays, path, cfg.footprint_length, cfg.footprint_width)
                else:
                    cells = footprint_cells(
                        self.bev, to_frame(frame.pose, path), cfg.footprint_length, cfg.footprint_width
                    )
                if cells is not None:
                    box, covered = cells
                    frame.votes[box][..., int(label)] += covered.astype(np.uint16)
                    frame.painted = True
        return self._retire(window_end)

    def flush(self) -> list[LabeledFrame]:
        """Retires every pending frame (end of the drive)."""
        out = []
        while self.pending:
            out += self._emit(self.pending.popleft(), "flush")
        return out

    def _left(self, frame: PendingFrame, path: np.ndarray) -> bool:
        if not frame.painted or len(path) == 0:
            return False
        local = to_frame(frame.pose, path)
        x_lo, x_hi, y_abs = self._area
        inside = (local[:, 0] >= x_lo) & (local[:, 0] <= x_hi) & (np.abs(local[:, 1]) <= y_abs)
        return not inside.any()

    def _retire(self, now: float) -> list[LabeledFrame]:
        cfg = self.config
        out = []
        while self.pending:
            if len(self.pending) > cfg.max_pending:
                out += self._emit(self.pending.popleft(), "pending")
            elif now - self.pending[0].stamp > cfg.max_delay:
                out += self._emit(self.pending.popleft(), "delay")
            else:
                break
        if self._last_window_start is None or not self.pending:
            return out
        # Future windows start after the newest one did: only poses from there on can still paint.
        path = self.poses.between(self._last_window_start, math.inf, 4 * cfg.pose_step)
        keep = collections.deque()
        for frame in self.pending:
            if self._left(frame, path):
                out += self._emit(frame, "left")
            else:
                keep.append(frame)
        self.pending = keep
        return out

    def _emit(self, frame: PendingFrame, reason: str) -> list[LabeledFrame]:
        mask = mask_from_votes(frame.votes, self.config.min_share, frame.valid)
        if not (mask != IGNORE).any():
            self.stats["unlabeled"] += 1
            return []
        self.stats["labeled"] += 1
        return [LabeledFrame(frame.stamp, frame.pose, mask, frame.payload, int(frame.votes.sum()), reason, frame.rays)]
