"""Tests of Table 3 (ssma map-eval): the per-class error on small grids with known answers,
grid alignment and file layout, the stamp ordering of the estimates bag, the input
accounting, and the replay of a small estimates bag through map_replay.launch into the
three real map_nodes."""

import json
import math
import os
import pathlib
import shutil
import subprocess
import sys
import types

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval import cli  # noqa: E402
from ssma_eval.table3 import (  # noqa: E402
    UNEXPLORED,
    ClassGrid,
    class_errors,
    comparison_figure,
    confusion,
    evaluate_maps,
    markdown,
    table3_errors,
)

REPO = pathlib.Path(__file__).resolve().parents[3]
L, M, H, OBST = 0, 1, 2, 100

# 4 x 4 ground truth: a low, a medium and a high band (rows are y).
GT = np.array(
    [
        [L, L, L, L],
        [M, M, M, M],
        [M, M, H, H],
        [H, H, H, H],
    ],
    np.uint8,
)


def test_identical_map_has_no_error():
    e = table3_errors(GT.copy(), GT)
    assert e == {"low": 0.0, "medium": 0.0, "high": 0.0, "mean": 0.0}


def test_known_misclassifications_give_the_known_error():
    m = GT.copy()
    m[0, 0] = M  # a low cell called medium: low FN, medium FP
    m[3, 3] = L  # a high cell called low: high FN, low FP
    e = table3_errors(m, GT)
    # |E| = 16; |M_c - G_c| summed: low 2, medium 1, high 1
    assert e["low"] == pytest.approx(2 / 16)
    assert e["medium"] == pytest.approx(1 / 16)
    assert e["high"] == pytest.approx(1 / 16)
    assert e["mean"] == pytest.approx(4 / 48)
    # a misclassified cell counts in two classes: mean = 2/3 of the error rate (2/16)
    assert e["mean"] == pytest.approx(2 / 3 * 2 / 16)


def test_every_cell_wrong():
    m = np.where(GT == H, L, GT + 1).astype(np.uint8)  # low->medium, medium->high, high->low
    e = table3_errors(m, GT)
    assert e["mean"] == pytest.approx(2 / 3)
    # low: 4 FN + 6 FP (the high cells called low) over 16
    assert e["low"] == pytest.approx(10 / 16)


def test_unexplored_cells_are_ignored():
    m = GT.copy()
    m[0, 0] = M
    m[3, 3] = L
    m[1:3, :3] = UNEXPLORED  # 6 cells unexplored, whatever their ground truth
    e = table3_errors(m, GT)
    assert e["low"] == pytest.approx(2 / 10)
    assert e["medium"] == pytest.approx(1 / 10)
    assert e["high"] == pytest.approx(1 / 10)
    # changing what lies under unexplored cells changes nothing
    gt2 = GT.copy()
    gt2[1:3, :3] = L
    assert table3_errors(m, gt2) == e


def test_obstacle_ground_truth_cells_are_excluded():
    gt = GT.copy()
    gt[1, 1] = OBST
    m = GT.copy()
    m[1, 1] = L  # the map has a class where the ground truth is a rock: not counted
    assert table3_errors(m, gt) == {"low": 0.0, "medium": 0.0, "high": 0.0, "mean": 0.0}
    assert confusion(m, gt).sum() == 15


def test_nothing_explored_gives_no_error_value():
    m = np.full(GT.shape, UNEXPLORED, np.uint8)
    assert table3_errors(m, GT) == {"low": None, "medium": None, "high": None, "mean": None}


def test_class_errors_from_a_confusion_matrix():
    # rows ground truth, columns map: 10 low (2 called medium), 5 medium, 5 high (1 called low)
    cm = np.array([[8, 2, 0], [0, 5, 0], [1, 0, 4]])
    e = class_errors(cm)
    assert e["low"] == pytest.approx(3 / 20)
    assert e["medium"] == pytest.approx(2 / 20)
    assert e["high"] == pytest.approx(1 / 20)


def grid(classes, ox, oy, res=0.25):
    return ClassGrid(np.asarray(classes, np.uint8), ox, oy, res)


def test_map_grid_lands_on_the_ground_truth_lattice():
    gt = grid(np.zeros((6, 8)), -1.0, -0.5)
    # a 2 x 3 map whose cell (0, 0) is centred at (-0.5, 0.0): ground-truth cell ix 2, iy 2
    m = grid([[L, M, H], [H, M, L]], -0.5, 0.0)
    out = m.on_lattice_of(gt)
    assert out.shape == (6, 8)
    np.testing.assert_array_equal(out[2:4, 2:5], m.classes)
    assert (out == UNEXPLORED).sum() == 48 - 6


def test_map_grid_partly_outside_the_ground_truth():
    gt = grid(np.zeros((4, 4)), 0.0, 0.0)
    m = grid([[L, M, H]], -0.25, 0.75)  # ix -1..1, iy 3
    out = m.on_lattice_of(gt)
    np.testing.assert_array_equal(out[3, :2], [M, H])
    assert (out != UNEXPLORED).sum() == 2


def test_misaligned_or_other_resolution_grid_is_refused():
    gt = grid(np.zeros((4, 4)), 0.0, 0.0)
    with pytest.raises(ValueError, match="lattice"):
        grid([[L]], 0.1, 0.0).on_lattice_of(gt)
    with pytest.raises(ValueError, match="resolution"):
        grid([[L]], 0.0, 0.0, res=0.1).on_lattice_of(gt)


def write_grid(directory: pathlib.Path, classes_by_row_iy: np.ndarray, ox: float, oy: float, res: float = 0.25):
    """A class grid in ssma_map's export layout (image row 0 = largest y)."""
    directory.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(directory / "mobility_class.png"), classes_by_row_iy[::-1])
    h, w = classes_by_row_iy.shape
    (directory / "mobility.yaml").write_text(
        f"frame_id: map\nresolution: {res}\norigin_x: {ox}\norigin_y: {oy}\nwidth: {w}\nheight: {h}\n"
        "class_image: mobility_class.png\n"
    )


def test_class_grid_files_read_with_row_zero_at_the_largest_y(tmp_path):
    classes = np.array([[L, M], [H, UNEXPLORED], [M, M]], np.uint8)  # row = iy
    write_grid(tmp_path / "g", classes, 1.0, 2.0)
    g = ClassGrid.load(tmp_path / "g", "mobility.yaml")
    np.testing.assert_array_equal(g.classes, classes)
    assert (g.origin_x, g.origin_y, g.resolution) == (1.0, 2.0, 0.25)


def test_class_grid_file_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match="mobility.yaml"):
        ClassGrid.load(tmp_path, "mobility.yaml")
    write_grid(tmp_path / "g", np.zeros((2, 2), np.uint8), 0.0, 0.0)
    (tmp_path / "g" / "mobility_class.png").unlink()
    with pytest.raises(ValueError, match="missing"):
        ClassGrid.load(tmp_path / "g", "mobility.yaml")


def test_evaluate_maps_coverage_markdown_and_figure():
    gt = grid(GT, 0.0, 0.0)
    full = GT.copy()
    half = GT.copy()
    half[:2] = UNEXPLORED
    result = evaluate_maps({"cnn": full, "lstm": half, "combined": full}, gt)
    assert result["explored_cells"] == 16
    assert result["explored_area_m2"] == pytest.approx(1.0)
    assert result["maps"]["lstm"]["coverage"] == pytest.approx(0.5)
    assert result["maps"]["cnn"]["accuracy"] == 1.0
    text = markdown(result)
    for row in ("| Low |", "| Medium |", "| High |", "| **MEAN** |"):
        assert row in text
    assert "(0.07)" in text  # the paper's combined mean beside ours
    img = comparison_figure(
        gt, {"cnn": full, "lstm": half, "combined": full}, result["errors"], np.array([[0, 0], [1, 1]])
    )
    assert img.ndim == 3 and img.shape[1] > 4 * img.shape[0] // 2


def test_stamp_order_releases_by_stamp_and_counts_late_messages():
    from ssma_eval.estimates_bag import stamp_order

    class T:
        def __init__(self, s):
            self.s = s

        def to_sec(self):
            return self.s

    def msg(stamp):
        return types.SimpleNamespace(header=types.SimpleNamespace(stamp=T(stamp)))

    # (topic, stamp, bag time): the camera frame of 1.0 is recorded after the IMU of 1.5
    stream = [("imu", 1.0, 1.0), ("imu", 1.5, 1.5), ("cam", 1.0, 1.6), ("imu", 2.0, 2.0), ("cam", 0.2, 9.0)]
    late = {}
    out = list(stamp_order(((tp, msg(s), T(t), None) for tp, s, t in stream), max_lag=1.0, late=late))
    assert [(tp, s) for s, tp, *_ in out] == [("imu", 1.0), ("cam", 1.0), ("imu", 1.5), ("imu", 2.0)]
    assert late == {"cam": 1}  # 8.8 s late, older than the frame already given


def test_camera_frames_in_a_gap_of_the_bags_tf_are_not_segmented():
    """The recorder dropped /tf from 2 s to 5 s: tf2 would place the frames of that time on
    a straight line across the gap. They are counted, not segmented; the others are."""
    from ssma_eval.estimates_bag import EstimatesConfig, _Writer

    class Sink:
        def write(self, *args, **kwargs):
            pass

    class NoEstimate:
        def estimate(self):
            return None

    writer = _Writer(Sink(), NoEstimate(), {}, {}, EstimatesConfig(), "map")
    writer.track = types.SimpleNamespace(add=lambda msg, static: None, xy=lambda *args: None)
    segmented = []
    writer._add_image = lambda stamp, msg: segmented.append(stamp)
    tf = types.SimpleNamespace(transforms=[])
    stream = [(round(k * 0.02, 6), "/tf", tf) for k in [*range(0, 101), *range(250, 301)]]
    stream += [(round(0.05 + k * 0.1, 6), "/camera/image_raw", None) for k in range(60)]
    for stamp, topic, msg in sorted(stream, key=lambda m: m[0]):
        writer.add(stamp, topic, msg, None, None)
    assert segmented == [round(0.05 + k * 0.1, 6) for k in [*range(0, 20), *range(50, 60)]]
    assert writer.in_tf_gap == {"frames": 30, "estimates": 0}
    assert not writer._in_tf_gap(1.01) and writer._in_tf_gap(3.0) and not writer._in_tf_gap(5.5)


def test_poses_of_a_file_replace_the_bags_odom_to_base_link(tmp_path):
    """map-eval --poses: each odom -> base_link the bag has is set to the file's pose at its
    stamp (other transforms kept); a /tf message at a stamp the file has no pose for is not
    written, and counted."""
    import rospy
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    from ssma_eval.estimates_bag import EstimatesConfig, _Writer
    from ssma_learning.pose_file import PoseFile

    written = []

    class Sink:
        def write(self, topic, msg, t, connection_header=None):
            written.append((topic, t.to_sec(), msg))

    class NoEstimate:
        def estimate(self):
            return None

    def tf(parent, child, t, x):
        m = TransformStamped()
        m.header.frame_id, m.child_frame_id, m.header.stamp = parent, child, rospy.Time.from_sec(t)
        m.transform.translation.x, m.transform.rotation.w = x, 1.0
        return m

    poses = tmp_path / "poses.txt"
    poses.write_text("1.0 10 20 0.5 0 0 0 1\n1.4 12 20 0.5 0 0 0.7071068 0.7071068\n")
    writer = _Writer(Sink(), NoEstimate(), {}, {}, EstimatesConfig(), "map", PoseFile(poses))
    for t in (1.25, 2.5):
        msg = TFMessage([tf("odom", "base_link", t, 99.0), tf("base_link", "wheel_front_left", t, 0.3)])
        writer.add(t, "/tf", msg, rospy.Time.from_sec(t), None)
    assert [(topic, t) for topic, t, _ in written] == [("/tf", 1.25)]
    base, wheel = written[0][2].transforms
    assert (base.transform.translation.x, base.transform.translation.y) == pytest.approx((11.25, 20.0))
    assert base.transform.rotation.z == pytest.approx(math.sin(0.625 * math.pi / 4), abs=1e-6)  # 5/8 of 90 deg
    assert wheel.transform.translation.x == 0.3
    assert writer.tf_without_pose == 1 and writer.tf_stamps == [1.25]


def test_input_accounting_counts_dropped_and_skipped():
    from ssma_eval.map_replay import input_accounting

    values = {
        "visual received": "9",
        "visual used": "7",
        "visual skipped no transform": "2",
        "visual skipped malformed": "0",
    }
    acc = input_accounting({"/cnn/map": {"stamp": 10.0, "values": values}}, {"/cnn/visual_probs": 10})
    assert acc["cnn"]["visual"] == {
        "in_bag": 10,
        "received": 9,
        "used": 7,
        "skipped_no_transform": 2,
        "skipped_malformed": 0,
        "dropped": 1,
    }
    assert acc["lstm"]["proprio"]["received"] is None  # no counts from that map


def test_missing_checkpoint_is_named(tmp_path, capsys):
    run = tmp_path / "run"
    (run / "ground_truth").mkdir(parents=True)
    (run / "collect.bag").write_bytes(b"")
    (run / "ground_truth" / "terrain.yaml").write_text("{}")
    ckpt = tmp_path / "a.pt"
    ckpt.write_bytes(b"")
    argv = [
        "map-eval",
        str(run),
        "--lstm",
        str(ckpt),
        "--cnn",
        str(tmp_path / "nope.pt"),
        "--combined-cnn",
        str(ckpt),
        "--out",
        str(tmp_path / "out"),
    ]
    assert cli.main(argv) == 2
    assert f"--cnn {tmp_path / 'nope.pt'}: no such checkpoint file" in capsys.readouterr().err
    argv[1] = str(tmp_path / "elsewhere")
    assert cli.main(argv) == 2
    assert "no collect.bag" in capsys.readouterr().err


# ---- the replay through the real map_nodes --------------------------------------------------

MAP_NODE = REPO / "devel" / "lib" / "ssma_map" / "map_node"
BEV = {"resolution": 0.1, "x_min": 2.0, "y_min": -1.0, "ground_z": -0.17}  # a 20 x 20 BEV


def _write_small_estimates_bag(path: pathlib.Path) -> tuple[float, float, dict]:
    """4 s: the vehicle still at (1, 2) facing +x; the LSTM says high, the CNN low, the
    combined CNN medium."""
    import rosbag
    import rospy
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    from ssma_eval.estimates_bag import probs_image_msg
    from ssma_msgs.msg import MobilityEstimate

    def tf(parent, child, t, x=0.0, y=0.0):
        m = TransformStamped()
        m.header.frame_id, m.child_frame_id, m.header.stamp = parent, child, rospy.Time.from_sec(t)
        m.transform.translation.x, m.transform.translation.y = x, y
        m.transform.rotation.w = 1.0
        return m

    counts = {"/mobility/proprio": 0, "/cnn/visual_probs": 0, "/combined/visual_probs": 0}
    start, end = 1.0, 5.0
    with rosbag.Bag(str(path), "w") as bag:
        bag.write(
            "/tf_static",
            TFMessage([tf("map", "odom", 0.0)]),
            rospy.Time.from_sec(start),
            connection_header={
                "latching": "1",
                "callerid": "/test",
                "topic": "/tf_static",
                "type": TFMessage._type,
                "md5sum": TFMessage._md5sum,
                "message_definition": TFMessage._full_text,
            },
        )
        for k in range(int((end - start) * 50) + 1):
            t = start + k * 0.02
            bag.write("/tf", TFMessage([tf("odom", "base_link", t, 1.0, 2.0)]), rospy.Time.from_sec(t))
            if k % 5 == 0 and t > start + 0.5:
                est = MobilityEstimate()
                est.header.stamp, est.header.frame_id = rospy.Time.from_sec(t), "odom"
                est.probabilities = [0.05, 0.05, 0.9]
                est.label = 2
                est.pose.position.x, est.pose.position.y, est.pose.orientation.w = 1.0, 2.0, 1.0
                bag.write("/mobility/proprio", est, rospy.Time.from_sec(t + 0.001))
                counts["/mobility/proprio"] += 1
            if k % 25 == 0 and t > start + 0.5:
                for topic, c in (("/cnn/visual_probs", L), ("/combined/visual_probs", M)):
                    p = np.full((20, 20, 3), 0.05, "<f4")
                    p[..., c] = 0.9
                    bag.write(
                        topic, probs_image_msg(rospy.Time.from_sec(t), "base_link", p), rospy.Time.from_sec(t + 0.05)
                    )
                    counts[topic] += 1
    return start, end, counts


@pytest.mark.skipif(not MAP_NODE.is_file() or shutil.which("roslaunch") is None, reason="map_node not built")
def test_replay_builds_the_three_maps(tmp_path):
    pytest.importorskip("rosbag")
    pytest.importorskip("ssma_msgs.msg")
    from ssma_eval.map_eval import load_maps
    from ssma_eval.map_replay import input_accounting

    bag = tmp_path / "estimates.bag"
    start, end, counts = _write_small_estimates_bag(bag)
    # In a process of its own: rospy allows one node per process, and pytest's is shared.
    script = (
        "import json, pathlib, sys\n"
        "from ssma_eval.map_replay import ReplayConfig, replay_maps\n"
        "out = pathlib.Path(sys.argv[1])\n"
        "geo = json.loads(sys.argv[2])\n"
        f"saved, diag = replay_maps(out / 'estimates.bag', out, {start}, {end}, geo, ReplayConfig())\n"
        "(out / 'replay.json').write_text(json.dumps({'saved': saved, 'diagnostics': diag}))\n"
    )
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([str(REPO / "src" / "ssma_eval" / "src"), os.environ.get("PYTHONPATH", "")]),
    )
    proc = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path), json.dumps({"cnn": BEV, "combined": BEV})],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads((tmp_path / "replay.json").read_text())
    saved, diagnostics = result["saved"], result["diagnostics"]
    assert set(saved) == {"cnn", "lstm", "combined"}
    acc = input_accounting(diagnostics, counts)
    for name, inputs in acc.items():
        for kind, c in inputs.items():
            assert c["used"] == c["in_bag"] > 0, (name, kind, c)

    gt = grid(np.zeros((80, 80), np.uint8), -5.0, -5.0)  # cell (ix, iy) at (-5 + 0.25 ix, -5 + 0.25 iy)
    maps = load_maps(tmp_path / "maps", gt)

    def cell(x, y):
        return int(round((y + 5.0) / 0.25)), int(round((x + 5.0) / 0.25))

    under, ahead = cell(1.0, 2.0), cell(1.0 + 3.0, 2.0)  # the vehicle; 3 m ahead, inside the BEV
    assert maps["lstm"][under] == H and maps["lstm"][ahead] == UNEXPLORED
    assert maps["cnn"][ahead] == L and maps["cnn"][under] == UNEXPLORED
    assert maps["combined"][under] == H and maps["combined"][ahead] == M
    # the BEV covers 2 x 2 m from 2 m ahead: 8 x 8 cells of 0.25 m
    assert abs(int((maps["cnn"] == L).sum()) - 64) <= 18
    assert (tmp_path / "maps" / "combined.ot").is_file() and (tmp_path / "maps" / "combined.bt").is_file()
    # roslaunch is gone
    assert subprocess.run(["pgrep", "-f", str(bag)], capture_output=True).returncode != 0
