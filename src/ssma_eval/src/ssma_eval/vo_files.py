"""The text files of ``ssma vo-export``'s folder (KITTI ``calib.txt``, TUM trajectories, wheel
speeds, gyro rates), written whole or not at all, and the ground truth's interpolation."""

from __future__ import annotations

import math
import os
import pathlib

import numpy as np


def write_text_atomic(path: pathlib.Path, text: str | bytes, sync: bool = True) -> None:
    """``path`` holds the old contents or ``text``, never a part: a temporary beside it (fsynced
    unless ``sync`` is False), then os.replace, atomic within a directory."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(text.encode() if isinstance(text, str) else text)
        if sync:
            f.flush()
            os.fsync(f.fileno())
    os.replace(tmp, path)


def interpolate_poses(t_src, xyz, quat_xyzw, t) -> tuple[np.ndarray, np.ndarray]:
    """(inside, poses): the mask of the stamps ``t`` within the samples' span and the 4x4 poses at
    those stamps, position linear and rotation slerp between the two samples around each. The
    samples need not be sorted; of samples with the same stamp the first is used."""
    from scipy.spatial.transform import Rotation, Slerp

    t_src, xyz, quat = np.asarray(t_src, float), np.asarray(xyz, float), np.asarray(quat_xyzw, float)
    t = np.asarray(t, float)
    order = np.argsort(t_src, kind="stable")
    t_src, first = np.unique(t_src[order], return_index=True)
    xyz, quat = xyz[order][first], quat[order][first]
    if len(t_src) < 2:
        return np.zeros(len(t), bool), np.zeros((0, 4, 4))
    inside = (t >= t_src[0]) & (t <= t_src[-1])
    tq = t[inside]
    poses = np.tile(np.eye(4), (len(tq), 1, 1))
    poses[:, :3, 3] = np.column_stack([np.interp(tq, t_src, xyz[:, k]) for k in range(3)])
    if len(tq):
        poses[:, :3, :3] = Slerp(t_src, Rotation.from_quat(quat))(tq).as_matrix()
    return inside, poses


def _w_positive(q: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) signed so that w >= 0 (q and -q are the same rotation)."""
    return q * np.where(q[..., 3:] < 0, -1.0, 1.0)


def tum_text(stamps, poses) -> str:
    """TUM lines ``t x y z qx qy qz qw`` of 4x4 ``poses``."""
    from scipy.spatial.transform import Rotation

    poses = np.asarray(poses, float).reshape(-1, 4, 4)
    if not len(poses):
        return ""
    q = _w_positive(Rotation.from_matrix(poses[:, :3, :3]).as_quat())
    rows = np.column_stack((np.asarray(stamps, float), poses[:, :3, 3], q))
    return "".join(" ".join(f"{v:.9f}" for v in row) + "\n" for row in rows)


def calib_text(K: np.ndarray) -> str:
    """KITTI calib.txt: P0..P3, all the projection of the one camera (no baseline)."""
    p = np.zeros((3, 4))
    p[:, :3] = K
    numbers = " ".join(f"{v:.12e}" for v in p.ravel())
    return "".join(f"P{i}: {numbers}\n" for i in range(4))


def jump_indices(t, xyz, max_speed: float) -> np.ndarray:
    """Indices of the poses reached from the one before faster than ``max_speed`` (m/s): vehicle
    resets. 5 cm of slack keeps a pose stamped at the same time as the one before."""
    t, xyz = np.asarray(t, float), np.asarray(xyz, float).reshape(len(t), -1)
    steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    return np.flatnonzero(steps > max_speed * np.diff(t) + 0.05) + 1


def imu_text(gyro: list, rotation: np.ndarray) -> str:
    """``stamp wx wy wz`` a line: the gyro's rates (rad/s) in base_link (``rotation``: the IMU
    frame's axes in base_link)."""
    rows = [(t, *(rotation @ np.array((x, y, z)))) for t, x, y, z, _ in gyro]
    return "".join(f"{t:.9f} {x:.9f} {y:.9f} {z:.9f}\n" for t, x, y, z in rows)


def wheel_speed_text(t: np.ndarray, wheels: list, wheel_radius: float) -> str:
    """``stamp speed`` a line: the wheels' mean speed (m/s, signed; wheel odometry, which slips)
    at each frame stamp, interpolated between the /vehicle/state samples around it."""
    w = np.asarray(wheels, float).reshape(-1, 2)
    if len(w) < 2:
        return ""
    speed = np.interp(t, w[:, 0], w[:, 1]) * 2.0 * math.pi / 60.0 * wheel_radius
    inside = (t >= w[0, 0]) & (t <= w[-1, 0])
    return "".join(f"{s:.9f} {v:.6f}\n" for s, v in zip(t[inside], speed[inside], strict=True))
