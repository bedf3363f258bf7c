"""ssma vo-poses: a VO camera trajectory as base_link poses in the world's odom frame, anchored
on the ground truth at the start and after each vehicle reset."""

import json
import math
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval import cli  # noqa: E402
from ssma_eval.vo_files import tum_text  # noqa: E402
from ssma_eval.vo_poses import VoPosesConfig, anchored_poses  # noqa: E402

# The optical frame (z forward, x right, y down) 0.4 m ahead of and 0.8 m above base_link.
MOUNT = np.eye(4)
MOUNT[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
MOUNT[:3, 3] = [0.4, 0.0, 0.8]


def pose(x, y, yaw):
    m = np.eye(4)
    m[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    m[:2, 3] = x, y
    return m


def drive():
    """10 Hz for 10 s: 1 m/s along a slow left turn from (3, 4); at 5 s a teleport to (20, -7)."""
    t = np.round(np.arange(100) * 0.1, 3)
    gt = []
    for k, tk in enumerate(t):
        start = (3.0, 4.0, 0.3) if k < 50 else (20.0, -7.0, -1.0)
        s = tk if k < 50 else tk - 5.0
        gt.append(pose(start[0], start[1], start[2]) @ pose(s, 0.0, 0.05 * s))
    return t, np.array(gt)


def odometry(gt, scale=1.0):
    """What a VO reports: camera poses from its own origin (base_link at the first frame), with a
    scale error, driving on through the teleport as if it were motion (it cannot know)."""
    rel = [np.eye(4)]
    for a, b in zip(gt[:-1], gt[1:], strict=True):
        step = np.linalg.inv(a) @ b
        if np.linalg.norm(step[:3, 3]) > 1.0:  # the teleport: the VO sees a plain step
            step = pose(0.1, 0.0, 0.0)
        step[:3, 3] *= scale
        rel.append(rel[-1] @ step)
    return np.array([r @ MOUNT for r in rel])


def test_exact_odometry_gives_the_ground_truth_after_every_anchor():
    t, gt = drive()
    stamps, base, fig = anchored_poses(t, odometry(gt), MOUNT, t, gt)
    assert np.allclose(stamps, t) and np.allclose(base, gt, atol=1e-9)
    assert (fig["anchors"], fig["resets"]) == (2, 1)
    assert fig["position_max_m"] == pytest.approx(0.0, abs=1e-6)
    assert fig["path_m"] == pytest.approx(9.8, abs=0.01)  # the teleport is not path


def test_drift_stays_in_between_anchors_and_start_only_keeps_the_teleport():
    t, gt = drive()
    _, base, fig = anchored_poses(t, odometry(gt, scale=1.1), MOUNT, t, gt)
    err = np.linalg.norm(base[:, :3, 3] - gt[:, :3, 3], axis=1)
    assert err[0] == pytest.approx(0.0, abs=1e-9) and err[50] == pytest.approx(0.0, abs=1e-9)  # anchors
    assert err[49] == pytest.approx(0.1 * 4.9, rel=0.05)  # 10 % of 4.9 m driven since the start
    assert fig["position_max_m"] == pytest.approx(err.max(), abs=1e-3)
    _, start_only, fig = anchored_poses(t, odometry(gt), MOUNT, t, gt, VoPosesConfig(anchor="start"))
    assert fig["anchors"] == 1 and np.allclose(start_only[:50], gt[:50], atol=1e-9)
    assert np.linalg.norm(start_only[50, :3, 3] - gt[50, :3, 3]) > 10  # driven through the teleport


def test_odometry_before_the_ground_truth_is_dropped():
    t, gt = drive()
    stamps, base, _ = anchored_poses(t, odometry(gt), MOUNT, t[10:], gt[10:])
    assert stamps[0] == pytest.approx(t[10]) and len(base) == 90
    assert np.allclose(base, gt[10:], atol=1e-9)


def test_the_command_writes_the_poses_and_names_a_bad_input(tmp_path, capsys):
    import yaml
    from scipy.spatial.transform import Rotation

    t, gt = drive()
    (tmp_path / "trajectory.txt").write_text(tum_text(t, odometry(gt)))
    (tmp_path / "groundtruth_base.txt").write_text(tum_text(t, gt))
    q = Rotation.from_matrix(MOUNT[:3, :3]).as_quat()
    mount = {"translation": MOUNT[:3, 3].tolist(), "rotation": q.tolist()}
    (tmp_path / "camera.yaml").write_text(yaml.safe_dump({"fx": 100.0, "base_to_camera": mount}))
    argv = ["vo-poses", "--est", str(tmp_path / "trajectory.txt"), "--camera", str(tmp_path / "camera.yaml")]
    argv += ["--gt", str(tmp_path / "groundtruth_base.txt"), "--out", str(tmp_path / "poses.txt")]
    assert cli.main([*argv, "--json", str(tmp_path / "poses.json")]) == 0
    rows = np.loadtxt(tmp_path / "poses.txt")
    assert rows.shape == (100, 8) and np.allclose(rows[:, 1:4], gt[:, :3, 3], atol=1e-6)
    assert json.loads((tmp_path / "poses.json").read_text())["resets"] == 1
    (tmp_path / "camera.yaml").write_text("fx: 100\n")
    assert cli.main(argv) == 2
    assert "camera.yaml: no base_to_camera" in capsys.readouterr().err
