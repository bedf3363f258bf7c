"""Bird's-eye-view datasets from recorded runs: BEV images with full and weak masks. ROS-free.

For each kept camera frame the vehicle pose at the frame's stamp (interpolated from
the ground-truth odometry) places the BEV grid on the world; the image is warped with
a ``BevProjector`` and the masks are looked up in the world's ground-truth class map
(full) and in its weak annotation (``weak_class_map``). Cells outside the camera's
view are IGNORE in both masks.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
from collections.abc import Iterable

import numpy as np

from ssma_learning.bev import BevProjector
from ssma_learning.bev_labels import IGNORE, GroundTruthMap, full_mask


@dataclasses.dataclass(frozen=True)
class PoseTrack:
    """Planar poses over time (map frame): t (n,), x, y, yaw (n,) with yaw unwrapped."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray

    def at(self, stamp: float) -> tuple[float, float, float] | None:
        """Pose at ``stamp`` by linear interpolation; None outside the track."""
        if len(self.t) < 2 or stamp < self.t[0] or stamp > self.t[-1]:
            return None
        return (
            float(np.interp(stamp, self.t, self.x)),
            float(np.interp(stamp, self.t, self.y)),
            float(np.interp(stamp, self.t, np.unwrap(self.yaw))),
        )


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
) -> BevSamples:
    """BEV samples of (stamp, rgb image) frames. A frame is kept when the vehicle moved at
    least ``min_spacing`` m since the last kept one and ``min_labeled`` of its cells are labeled."""
    cfg = projector.config
    out = {k: [] for k in ("images", "valid", "full", "weak", "stamps", "poses")}
    last = None
    for stamp, image in frames:
        pose = track.at(stamp)
        if pose is None or (last is not None and np.hypot(pose[0] - last[0], pose[1] - last[1]) < min_spacing):
            continue
        bev, valid = projector.project(image)
        full = full_mask(gt, cfg, pose, valid)
        if np.mean(full != IGNORE) < min_labeled:
            continue
        out["images"].append(bev)
        out["valid"].append(valid)
        out["full"].append(full)
        out["weak"].append(full_mask(weak, cfg, pose, valid))
        out["stamps"].append(stamp)
        out["poses"].append(pose)
        last = pose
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
