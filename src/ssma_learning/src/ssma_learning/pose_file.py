"""Poses of base_link from a TUM trajectory file, in place of a bag's ground truth.

``ssma train-ssl --poses FILE`` and ``ssma map-eval --poses FILE`` replay a recorded drive with
the poses of another source, e.g. visual odometry (``ssma vo-poses`` writes them): each
ground-truth pose the replay meets at stamp t is replaced by the file's pose at t, position
linear and rotation slerp between the two lines around t. Outside the file's span, or where
its two lines around t are more than ``max_gap`` s apart, there is no pose (``at`` gives None)
and the replay drops that ground-truth pose too.

File: ``t x y z qx qy qz qw`` a line (base_link in the odom frame), stamps increasing; ``#``
lines and blank lines are skipped. PoseFileError names the file and line of a bad one.
"""

from __future__ import annotations

import bisect
import math
import os
import pathlib

import numpy as np


class PoseFileError(RuntimeError):
    """A pose file that cannot be used; the message names the file (and line)."""


class PoseFile:
    """The poses of a TUM file, looked up by stamp."""

    def __init__(self, path: os.PathLike | str, max_gap: float = 0.5):
        self.path = pathlib.Path(path)
        self.max_gap = float(max_gap)
        self.t, self.xyz, self.quat = read_tum(self.path)
        self._t = self.t.tolist()  # bisect on a list: ~10x faster than numpy for one stamp
        self.asked = self.missing = 0  #: lookups, and those without a pose

    def __len__(self) -> int:
        return len(self._t)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(xyz, quaternion x y z w) at ``t``, or None (outside the span, or in a gap)."""
        self.asked += 1
        i = bisect.bisect_left(self._t, t)
        if i < len(self._t) and self._t[i] == t:
            return self.xyz[i].copy(), self.quat[i].copy()
        if i == 0 or i == len(self._t) or self._t[i] - self._t[i - 1] > self.max_gap:
            self.missing += 1
            return None
        a, b = i - 1, i
        u = (t - self._t[a]) / (self._t[b] - self._t[a])
        return self.xyz[a] + u * (self.xyz[b] - self.xyz[a]), slerp(self.quat[a], self.quat[b], u)


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """The unit quaternion ``u`` of the way from ``q0`` to ``q1`` (x y z w; the shorter arc)."""
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly the same rotation: linear, normalised
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = math.acos(min(dot, 1.0))
    s = math.sin(theta)
    return (math.sin((1.0 - u) * theta) / s) * q0 + (math.sin(u * theta) / s) * q1


def read_tum(
    path: os.PathLike | str, what: str = "pose file", min_poses: int = 2
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps, positions (n, 3), unit quaternions x y z w (n, 4)) of a TUM file; PoseFileError
    names the file and line of a bad one (``what`` the file is, when there is none; fewer than
    ``min_poses`` poses are refused)."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise PoseFileError(f"{path}: no such {what}")
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise PoseFileError(f"{path}: cannot read it ({err})") from err
    rows, last = [], None
    for number, line in enumerate(lines, 1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        where = f"{path}:{number}"
        fields = text.split()
        if len(fields) != 8:
            raise PoseFileError(f"{where}: {len(fields)} fields, a TUM line has 8 (t x y z qx qy qz qw): {text[:80]!r}")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise PoseFileError(f"{where}: not a number in {text[:80]!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise PoseFileError(f"{where}: a value is not finite: {text[:80]!r}")
        norm = math.sqrt(sum(v * v for v in values[4:]))
        if norm < 1e-6:
            raise PoseFileError(f"{where}: the quaternion is zero")
        if last is not None and values[0] <= last:
            raise PoseFileError(f"{where}: stamp {fields[0]} is not after the one before ({last!r})")
        last = values[0]
        rows.append(values[:4] + [v / norm for v in values[4:]])
    if not rows:
        raise PoseFileError(f"{path}: no poses")
    if len(rows) < min_poses:
        raise PoseFileError(f"{path}: {len(rows)} poses, at least {min_poses} are needed")
    data = np.asarray(rows, float)
    return data[:, 0], data[:, 1:4], data[:, 4:8]
