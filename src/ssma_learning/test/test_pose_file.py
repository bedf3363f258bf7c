"""PoseFile: a TUM file's poses looked up by stamp (train-ssl / map-eval --poses)."""

import math
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_learning.pose_file import PoseFile, PoseFileError, slerp  # noqa: E402
from ssma_learning.ros.poses import pose6  # noqa: E402


def yaw_q(yaw):
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


def write(path, rows):
    path.write_text("# t x y z qx qy qz qw\n" + "".join(" ".join(map(str, r)) + "\n" for r in rows))
    return path


def test_poses_between_lines_are_interpolated_and_none_outside_or_in_a_gap(tmp_path):
    f = PoseFile(
        write(
            tmp_path / "p.txt",
            [[1.0, 0, 0, 0, *yaw_q(0.0)], [1.1, 1.0, 2.0, 0.2, *yaw_q(0.4)], [5.0, 9, 9, 9, *yaw_q(0.0)]],
        )
    )
    xyz, q = f.at(1.05)
    assert xyz == pytest.approx([0.5, 1.0, 0.1])
    x, y, yaw, z, roll, pitch = pose6(xyz, q)
    assert (x, y, z, yaw, roll, pitch) == pytest.approx((0.5, 1.0, 0.1, 0.2, 0.0, 0.0))
    assert f.at(1.1)[0] == pytest.approx([1.0, 2.0, 0.2])  # a line's own stamp: that line
    assert f.at(0.99) is None and f.at(5.01) is None  # outside the span
    assert f.at(3.0) is None  # 3.9 s between the lines around it: more than max_gap
    assert (f.asked, f.missing) == (5, 3)


def test_slerp_takes_the_shorter_arc_and_stays_unit():
    q0, q1 = np.array(yaw_q(0.1)), -np.array(yaw_q(0.5))  # -q1 is the same rotation as q1
    q = slerp(q0, q1, 0.5)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert 2 * math.atan2(q[2], q[3]) * np.sign(q[3]) == pytest.approx(0.3)


@pytest.mark.parametrize(
    "text, message",
    [
        ("1 2 3\n", "3 fields"),
        ("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", "is not after"),
        ("1 0 0 nan 0 0 0 1\n2 0 0 0 0 0 0 1\n", "not finite"),
        ("1 0 0 0 0 0 0 0\n2 0 0 0 0 0 0 1\n", "quaternion is zero"),
        ("1 0 0 x 0 0 0 1\n", "not a number"),
        ("1 0 0 0 0 0 0 1\n", "at least 2"),
    ],
)
def test_a_bad_file_is_named_with_its_line(tmp_path, text, message):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(PoseFileError, match=message) as err:
        PoseFile(path)
    assert str(path) in str(err.value)
    with pytest.raises(PoseFileError, match="no such pose file"):
        PoseFile(tmp_path / "missing.txt")
