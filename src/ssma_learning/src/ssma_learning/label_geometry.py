"""The geometry of the label projection (:mod:`ssma_learning.label_projection`): rotations of
quaternions and Euler angles, map poses in a frame's base_link, and the BEV cells a vehicle
footprint covers, on the frame's flat ground (``footprint_cells``) or where the camera's rays
meet it (``FrameRays``, ``footprint_cells_seen``). ROS-free; re-exported by
:mod:`ssma_learning.label_projection`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ssma_learning.bev import BevConfig
from ssma_learning.vehicle import VEHICLE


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
