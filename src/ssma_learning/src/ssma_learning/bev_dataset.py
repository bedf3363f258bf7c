"""Bird's-eye-view datasets from recorded runs: BEV images with full and weak masks. ROS-free.

For each kept camera frame the vehicle pose at the frame's stamp (interpolated from
the ground-truth odometry) places the BEV grid on the world; the image is warped with
a ``BevProjector`` and the masks are looked up in the world's ground-truth class map
(full) and in its weak annotation (``weak_class_map``). Cells outside the camera's
view are IGNORE in both masks.

Where the world's heights are known (``TerrainHeights``) and the track has the full
6-DoF pose, each cell takes the class where its camera ray meets the terrain
(``cells_on_terrain``); otherwise the class under its flat point with the planar pose.
On a default scenario's evaluation worlds (run 17, its supervised CNN) the planar masks
disagreed with what tilted frames show: the CNN's pixel error grew from 3.1 % below 1 deg
of roll and pitch to 9.3 % at 3-5 deg against the planar masks and stayed at 1.8-3.5 % at
every tilt against the ray-cast ones (every third frame: 5.33 % -> 2.84 % overall); its
mean recall on all the frames, full masks 94.15 -> 96.83 %, weak 94.33 -> 95.49 %.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
from collections.abc import Iterable

import numpy as np

from ssma_learning.bev import BevProjector
from ssma_learning.bev_labels import IGNORE, GroundTruthMap, TerrainHeights, cells_on_terrain, full_mask
from ssma_learning.label_projection import quaternion_matrix


@dataclasses.dataclass(frozen=True)
class PoseTrack:
    """Poses over time (map frame): t (n,), x, y, yaw (n,) with yaw unwrapped; optionally z (n,)
    and the orientation quaternions ``quat`` (n, 4: x, y, z, w) for the 6-DoF pose.

    A stamp between two poses more than ``max_gap`` s apart has no pose: a recorder under
    load drops odometry for seconds at a time (measured: 7 gaps, 43 s of a 300 s bag), and
    a straight line across such a gap places the frame where the vehicle never was, with
    the ground-truth labels of that place. Nor between two poses farther apart than
    ``max_speed`` allows (the simulator's driver teleported the vehicle)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    max_gap: float = 0.5  #: s; the odometry is 50 Hz
    max_speed: float = 10.0  #: m/s
    z: np.ndarray | None = None
    quat: np.ndarray | None = None

    @property
    def has_3d(self) -> bool:
        return self.z is not None and self.quat is not None

    def _bracket(self, stamp: float) -> tuple[int, int, float] | None:
        """(i0, i1, f): the pose at ``stamp`` is f of the way from sample i0 to sample i1."""
        if len(self.t) < 2 or stamp < self.t[0] or stamp > self.t[-1]:
            return None
        i = int(np.searchsorted(self.t, stamp))
        if self.t[i] == stamp:
            return i, i, 0.0
        dt = self.t[i] - self.t[i - 1]
        if dt > self.max_gap or math.hypot(self.x[i] - self.x[i - 1], self.y[i] - self.y[i - 1]) > (
            self.max_speed * dt + 1e-3
        ):
            return None
        return i - 1, i, (stamp - self.t[i - 1]) / dt  # > 0: t[i - 1] < stamp < t[i]

    def at(self, stamp: float) -> tuple[float, float, float] | None:
        """Pose at ``stamp`` by linear interpolation; None outside the track or across a gap."""
        b = self._bracket(stamp)
        if b is None:
            return None
        i0, i1, f = b
        return tuple(float(v[i0] + f * (v[i1] - v[i0])) for v in (self.x, self.y, self.yaw))

    def matrix_at(self, stamp: float) -> np.ndarray | None:
        """4x4 pose of base_link in the map at ``stamp`` (position interpolated linearly, the
        quaternion normalised-linearly: samples 20 ms apart); None where :meth:`at` is None
        or the track has no 6-DoF pose."""
        b = self._bracket(stamp) if self.has_3d else None
        if b is None:
            return None
        i0, i1, f = b
        q0, q1 = self.quat[i0], self.quat[i1]
        q = (1 - f) * q0 + f * (q1 if np.dot(q0, q1) >= 0 else -q1)
        m = np.eye(4)
        m[:3, :3] = quaternion_matrix(*(q / np.linalg.norm(q)))
        m[:3, 3] = [v[i0] + f * (v[i1] - v[i0]) for v in (self.x, self.y, self.z)]
        return m

    def gaps(self) -> tuple[int, float]:
        """(number, total s) of the intervals that :meth:`at` refuses for their length."""
        d = np.diff(self.t)
        long = d > self.max_gap
        return int(long.sum()), float(d[long].sum())


@dataclasses.dataclass(frozen=True)
class BevSamples:
    images: np.ndarray  #: (N, rows, cols, 3) uint8 BEV images
    valid: np.ndarray  #: (N, rows, cols) bool, inside the camera's view
    full: np.ndarray  #: (N, rows, cols) uint8 class per cell, IGNORE where unlabeled
    weak: np.ndarray  #: (N, rows, cols) uint8 weak class per cell
    stamps: np.ndarray  #: (N,) s
    poses: np.ndarray  #: (N, 3) x, y, yaw of the vehicle at each stamp


def build_bev_samples(
    frames: Iterable[tuple[float, np.ndarray]],
    track: PoseTrack,
    projector: BevProjector,
    gt: GroundTruthMap,
    weak: GroundTruthMap,
    min_spacing: float = 0.0,
    min_labeled: float = 0.05,
    stats: dict | None = None,
    terrain: TerrainHeights | None = None,
) -> BevSamples:
    """BEV samples of (stamp, rgb image) frames. A frame is kept when the track has its pose
    (:meth:`PoseTrack.at`), the vehicle moved at least ``min_spacing`` m since the last kept
    one and ``min_labeled`` of its cells are labeled. ``stats`` (a dict) gets
    ``frames_without_pose``: the frames dropped for a gap of the track (or outside it).
    With ``terrain`` (and a 6-DoF track) the masks follow the cells' camera rays onto it."""
    if terrain is not None and not track.has_3d:
        raise ValueError("masks cast onto the terrain need the track's z and orientation")
    cfg = projector.config
    out = {k: [] for k in ("images", "valid", "full", "weak", "stamps", "poses")}
    last = None
    without_pose = 0
    for stamp, image in frames:
        pose = track.at(stamp)
        without_pose += pose is None
        if pose is None or (last is not None and np.hypot(pose[0] - last[0], pose[1] - last[1]) < min_spacing):
            continue
        bev, valid = projector.project(image)
        cells = None
        if terrain is not None:
            cells = cells_on_terrain(cfg, track.matrix_at(stamp), projector.camera_origin, terrain, projector.ground_z)
        full = full_mask(gt, cfg, pose, valid, cells)
        if np.mean(full != IGNORE) < min_labeled:
            continue
        out["images"].append(bev)
        out["valid"].append(valid)
        out["full"].append(full)
        out["weak"].append(full_mask(weak, cfg, pose, valid, cells))
        out["stamps"].append(stamp)
        out["poses"].append(pose)
        last = pose
    if stats is not None:
        stats["frames_without_pose"] = without_pose
    rows, cols = cfg.rows, cfg.cols
    return BevSamples(
        images=np.asarray(out["images"], np.uint8).reshape(-1, rows, cols, 3),
        valid=np.asarray(out["valid"], bool).reshape(-1, rows, cols),
        full=np.asarray(out["full"], np.uint8).reshape(-1, rows, cols),
        weak=np.asarray(out["weak"], np.uint8).reshape(-1, rows, cols),
        stamps=np.asarray(out["stamps"], float),
        poses=np.asarray(out["poses"], float).reshape(-1, 3),
    )


def save_bev_samples(samples: BevSamples, path: str | os.PathLike, meta: dict) -> pathlib.Path:
    """Writes ``path`` (.npz, compressed) and ``path``.json atomically."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.npz")
    np.savez_compressed(tmp, **dataclasses.asdict(samples))
    os.replace(tmp, path)
    meta_path = path.with_suffix(".json")
    tmp_meta = meta_path.with_name(f".{meta_path.name}.tmp")
    tmp_meta.write_text(json.dumps({**meta, "samples": int(len(samples.stamps))}, indent=2))
    os.replace(tmp_meta, meta_path)
    return path


def load_bev_samples(path: str | os.PathLike) -> BevSamples:
    with np.load(path) as data:
        return BevSamples(**{f.name: data[f.name] for f in dataclasses.fields(BevSamples)})
