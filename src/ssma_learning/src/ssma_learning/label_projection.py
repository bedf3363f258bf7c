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

The geometry (rotations, footprints, camera rays) is in :mod:`ssma_learning.label_geometry`,
the pose history in :mod:`ssma_learning.pose_history`; their names are importable from here too.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Any

import numpy as np

from ssma_learning.bev import BevConfig
from ssma_learning.bev_labels import IGNORE
from ssma_learning.label_geometry import (
    FrameRays,
    euler_of,
    footprint_cells,
    footprint_cells_seen,
    footprint_points,
    quaternion_matrix,
    rotations,
    to_frame,
)
from ssma_learning.pose_history import PoseHistory
from ssma_learning.vehicle import VEHICLE

__all__ = [
    "FrameLabeler",
    "FrameRays",
    "LabeledFrame",
    "PendingFrame",
    "PoseHistory",
    "ProjectionConfig",
    "euler_of",
    "footprint_cells",
    "footprint_cells_seen",
    "footprint_points",
    "mask_from_votes",
    "quaternion_matrix",
    "rotations",
    "to_frame",
]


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
