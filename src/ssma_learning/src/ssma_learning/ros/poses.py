"""Poses of geometry_msgs messages, and the frame selection by distance driven or angle turned.

Shared by ssl_node (poses from TF) and the offline replays of ``ssma train-ssl`` and
``ssma score-lstm`` (poses from a bag's odometry).
"""

from __future__ import annotations

import math


def yaw_of(q) -> float:
    """The yaw (rad) of a geometry_msgs quaternion."""
    from ssma_learning.label_projection import euler_of

    return euler_of(q.x, q.y, q.z, q.w)[2]


def pose_of(position, q) -> tuple[float, float, float, float, float, float]:
    """(x, y, yaw, z, roll, pitch) of a geometry_msgs position (or translation) and quaternion:
    PoseHistory.add's order."""
    from ssma_learning.label_projection import euler_of

    roll, pitch, yaw = euler_of(q.x, q.y, q.z, q.w)
    return position.x, position.y, yaw, position.z, roll, pitch


def pose6(xyz, quat_xyzw) -> tuple[float, float, float, float, float, float]:
    """:func:`pose_of` of a position (x, y, z) and a quaternion (x, y, z, w) as sequences."""
    from ssma_learning.label_projection import euler_of

    roll, pitch, yaw = euler_of(*map(float, quat_xyzw))
    return float(xyz[0]), float(xyz[1]), yaw, float(xyz[2]), roll, pitch


class FrameSelector:
    """Keeps a frame every ``spacing`` m driven or ``turn`` rad turned since the last one kept."""

    def __init__(self, spacing: float, turn: float):
        self.spacing, self.turn, self.last = spacing, turn, None

    def keep(self, pose) -> bool:
        if self.last is not None:
            moved = math.hypot(pose[0] - self.last[0], pose[1] - self.last[1])
            turned = abs(math.remainder(pose[2] - self.last[2], 2 * math.pi))
            if moved < self.spacing and turned < self.turn:
                return False
        self.last = pose
        return True
