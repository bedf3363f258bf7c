"""Tests of the rviz snapshot of ``ssma map-eval --snapshots`` (ssma_eval.map_snapshot,
nodes/map_snapshot_node.py): the layout and palette without ROS, and a small estimates bag
replayed through the real map_nodes into the real rviz on Xvfb, whose PNG must show the
combined map and the ground truth side by side, in the report's palette, with the legend."""

import json
import os
import pathlib
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval.map_snapshot import (  # noqa: E402
    BACKGROUND,
    LIGHTING,
    OBSTACLE,
    TITLES,
    ground_truth_triangles,
    layout,
    legend_entries,
    marker_bounds,
    palette_classes,
    panel_counts,
    render_area,
    rviz_config,
)
from ssma_eval.table3 import COLORS, ClassGrid  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[3]
L, M, H = 0, 1, 2
SCREEN = (1600, 1000)


def gt_grid(classes, origin=(-5.0, -5.0), res=0.25):
    return ClassGrid(np.asarray(classes, np.uint8), origin[0], origin[1], res)


# ---- without ROS ------------------------------------------------------------------------------


def test_layout_fits_both_maps_titles_and_legend_in_the_view():
    gt = gt_grid(np.zeros((80, 80)))
    area = layout((0.0, 1.0, 10.0, 5.0), gt, SCREEN, margin=1.0)
    assert (area.x0, area.y0, area.x1, area.y1) == (-1.0, 0.0, 11.0, 6.0)
    assert area.offset > area.width  # a gap between the map and the ground truth
    left, top, width, height = render_area(SCREEN)
    panels = area.panels(SCREEN)
    lu0, lv0, lu1, lv1 = panels["learned"]
    gu0, gv0, gu1, gv1 = panels["ground_truth"]
    assert left <= lu0 < lu1 < gu0 < gu1 <= left + width  # side by side, inside the view
    assert (lv0, lv1) == (gv0, gv1) and top <= lv0 < lv1 <= top + height
    assert abs((lu1 - lu0) - (gu1 - gu0)) <= 1  # the same scale
    assert lu0 + (lu1 - lu0) // 2 < left + width // 2 < gu0  # the view's middle is in the gap
    # titles over the panels, the legend under them, both inside the view
    texts = {t: area.pixel(x, y, SCREEN) for t, (x, y), _ in legend_entries(area)}
    for title in TITLES:
        assert top < texts[title][1] < lv0
    assert lu0 < texts[TITLES[0]][0] < lu1 and gu0 < texts[TITLES[1]][0] < gu1
    for word in ("low", "medium", "high"):
        assert lv1 < texts[word][1] < top + height
    # a tall area is fitted by its height
    tall = layout((0.0, 0.0, 2.0, 40.0), gt, SCREEN, margin=0.0)
    assert tall.height * tall.scale <= height - 2 * 2.5 * 26


def test_layout_without_markers_shows_the_whole_ground_truth():
    gt = gt_grid(np.zeros((8, 4)), origin=(1.0, 2.0), res=0.5)
    area = layout(None, gt, SCREEN, margin=0.0)
    assert (area.x0, area.y0, area.x1, area.y1) == (0.75, 1.75, 2.75, 5.75)


def test_ground_truth_triangles_cover_the_area_cell_by_cell_in_runs():
    classes = np.full((80, 80), H, np.uint8)
    classes[:, :20] = L  # x < 0
    classes[10, 30] = OBSTACLE  # (2.5, -2.5)
    classes[11, 16] = 7  # (-1, -2.25) unlabeled: not drawn
    gt = gt_grid(classes)
    area = layout((-1.0, -3.0, 3.0, 1.0), gt, SCREEN, margin=0.0)
    vertices, colours = ground_truth_triangles(gt, area)
    assert len(vertices) == len(colours) and len(vertices) % 6 == 0
    tri = vertices.reshape(-1, 3, 2)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    areas = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))
    per_colour = {k: areas[colours[::3] == k].sum() / 0.25**2 for k in (0, 1, 2, 3)}
    # cells centred in [-1, 3] x [-3, 1]: 17 x 17, one unlabeled
    assert per_colour == pytest.approx({0: 4 * 17 - 1, 1: 0, 2: 13 * 17 - 1, 3: 1})
    assert vertices[:, 0].min() == -1.125 and vertices[:, 0].max() == 3.125
    assert vertices[:, 1].min() == -3.125 and vertices[:, 1].max() == 1.125
    # runs, not cells: 2 a row (low, high), 2 more in the obstacle's (high, obstacle, high);
    # the unlabeled cell only shortens its row's low run
    assert len(tri) == 2 * (2 * 17 + 2)
    assert (vertices[colours == 0][:, 0] <= 0.0).all() and (vertices[colours == 2][:, 0] >= -0.125).all()


def test_nothing_of_the_ground_truth_in_an_area_beside_it():
    gt = gt_grid(np.zeros((8, 8)))
    area = layout((50.0, 50.0, 60.0, 60.0), gt, SCREEN, margin=0.0)
    vertices, colours = ground_truth_triangles(gt, area)
    assert vertices.shape == (0, 2) and colours.shape == (0,)


def test_marker_bounds():
    assert marker_bounds([]) is None and marker_bounds([[]]) is None
    assert marker_bounds([[(1, 2), (3, -1)], [], [(0.5, 4)]]) == (0.5, -1, 3, 4)


def test_palette_pixels_as_rviz_lights_them():
    image = np.zeros((2, 6, 3), np.uint8)
    image[0, :3] = COLORS
    image[1, :3] = (COLORS * LIGHTING).astype(np.uint8)
    image[0, 3] = BACKGROUND
    image[0, 4] = (0, 0, 0)
    image[0, 5] = (200, 60, 20)  # blue: no class
    image[1, 3:] = (COLORS[0] * 0.45).astype(np.uint8)  # the dark edge of a red cube
    assert palette_classes(image).tolist() == [[L, M, H, -1, -1, -1], [L, M, H, -1, -1, -1]]
    counts = panel_counts(image, {"a": [0, 0, 2, 2], "b": [2, 0, 6, 2]})
    assert counts == {"a": {"low": 2, "medium": 2, "high": 0}, "b": {"low": 0, "medium": 0, "high": 2}}


def test_rviz_config_fits_the_view_and_names_the_topics(tmp_path):
    gt = gt_grid(np.zeros((80, 80)))
    area = layout((0.0, 0.0, 10.0, 5.0), gt, SCREEN)
    out = tmp_path / "snap.rviz"
    rviz_config(REPO / "config" / "rviz" / "map_snapshot.rviz", out, area, "/m/markers", "/snap/scene", "1600x1000x24")
    config = yaml.safe_load(out.read_text())
    view = config["Visualization Manager"]["Views"]["Current"]
    assert view["Class"] == "rviz/TopDownOrtho"
    assert (view["X"], view["Y"], view["Scale"]) == (area.centre[0], area.centre[1], area.scale)
    topics = [d["Marker Topic"] for d in config["Visualization Manager"]["Displays"]]
    assert topics == ["/m/markers", "/snap/scene"]
    assert config["Panels"] == []  # the whole window is the 3D view (render_area)
    assert config["Window Geometry"]["Width"] == 1600 and config["Window Geometry"]["Height"] == 1000


# ---- the replay into the real map_nodes and rviz ----------------------------------------------

MAP_NODE = REPO / "devel" / "lib" / "ssma_map" / "map_node"
BEV = {"resolution": 0.1, "x_min": 2.0, "y_min": -1.5, "ground_z": -0.17}  # 30 x 30 px: 3 x 3 m


def _write_estimates_bag(path: pathlib.Path) -> tuple[float, float]:
    """4 s: the vehicle still at (1, 2) facing +x; the LSTM says low (under it), the combined
    CNN low, medium and high in bands 1 m deep, 3 to 4, 4 to 5 and 5 to 6 m along x."""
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

    probs = np.full((30, 30, 3), 0.05, "<f4")
    for c, rows in ((H, slice(0, 10)), (M, slice(10, 20)), (L, slice(20, 30))):  # row 0: farthest
        probs[rows, :, c] = 0.9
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
                est.probabilities = [0.9, 0.05, 0.05]
                est.label = L
                est.pose.position.x, est.pose.position.y, est.pose.orientation.w = 1.0, 2.0, 1.0
                bag.write("/mobility/proprio", est, rospy.Time.from_sec(t + 0.001))
            if k % 25 == 0 and t > start + 0.5:
                for topic in ("/cnn/visual_probs", "/combined/visual_probs"):
                    msg = probs_image_msg(rospy.Time.from_sec(t), "base_link", probs)
                    bag.write(topic, msg, rospy.Time.from_sec(t + 0.05))
    return start, end


def _write_ground_truth(directory: pathlib.Path) -> pathlib.Path:
    """80 x 80 cells of 0.25 m from (-5, -5): low for x < 2.5, medium to 4.5, high beyond,
    an obstacle at (3, 2)."""
    directory.mkdir(parents=True)
    x = -5.0 + 0.25 * np.arange(80)
    classes = np.where(x < 2.5, L, np.where(x < 4.5, M, H)).astype(np.uint8)[None, :].repeat(80, 0)
    classes[int((2.0 + 5.0) / 0.25), int((3.0 + 5.0) / 0.25)] = OBSTACLE
    cv2.imwrite(str(directory / "terrain_class.png"), classes[::-1])  # row 0 = largest y
    meta = {
        "resolution": 0.25,
        "origin_x": -5.0,
        "origin_y": -5.0,
        "width": 80,
        "height": 80,
        "class_image": "terrain_class.png",
    }
    (directory / "terrain.yaml").write_text(yaml.safe_dump(meta))
    return directory / "terrain.yaml"


def _band_order(classes: np.ndarray) -> list[int]:
    """The classes of a panel from left to right, by their pixels' mean column."""
    present = [c for c in (L, M, H) if (classes == c).any()]
    return sorted(present, key=lambda c: np.nonzero(classes == c)[1].mean())


@pytest.mark.skipif(
    not MAP_NODE.is_file()
    or not all(shutil.which(p) for p in ("roslaunch", "rviz", "Xvfb", "import", "setpriv")),
    reason="needs map_node built, roslaunch, rviz, Xvfb, ImageMagick's import and setpriv",
)
def test_snapshot_shows_the_learned_map_beside_the_ground_truth_in_the_palette(tmp_path):
    pytest.importorskip("rosbag")
    pytest.importorskip("ssma_msgs.msg")
    bag = tmp_path / "estimates.bag"
    start, end = _write_estimates_bag(bag)
    terrain = _write_ground_truth(tmp_path / "ground_truth")
    # In a process of its own: rospy allows one node per process, and pytest's is shared.
    script = (
        "import json, pathlib, sys\n"
        "from ssma_eval.map_replay import ReplayConfig, replay_maps\n"
        "out = pathlib.Path(sys.argv[1])\n"
        "geo = json.loads(sys.argv[2])\n"
        f"replay_maps(out / 'estimates.bag', out, {start}, {end}, geo, ReplayConfig(), pathlib.Path(sys.argv[3]))\n"
    )
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([str(REPO / "src" / "ssma_eval" / "src"), os.environ.get("PYTHONPATH", "")]),
    )
    proc = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path), json.dumps({"cnn": BEV, "combined": BEV}), str(terrain)],
        env=env,
        capture_output=True,
        text=True,
        timeout=400,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = json.loads((tmp_path / "snapshots" / "snapshots.json").read_text())
    assert not info.get("error"), info
    assert info["complete"] and not info["blank"], info
    assert info["map_cubes"] > 0 and info["take_s"] > 0 and info["settle_s"] >= 0
    image = cv2.imread(str(tmp_path / "snapshots" / info["file"]), cv2.IMREAD_COLOR)
    assert image.shape[:2] == (SCREEN[1], SCREEN[0])

    # The two panels: rows of the maps, the left and the right half of the view.
    left, top, width, height = render_area(SCREEN)
    middle = left + width // 2
    v0, v1 = info["panels_px"]["learned"][1], info["panels_px"]["learned"][3]
    classes = palette_classes(image)
    learned, truth = classes[v0:v1, left:middle], classes[v0:v1, middle : left + width]
    for name, panel in (("learned map", learned), ("ground truth", truth)):
        counts = [int((panel == c).sum()) for c in (L, M, H)]
        assert min(counts) > 200, (name, counts)
        # low nearest the vehicle, then medium, then high, along +x (to the right)
        assert _band_order(panel) == [L, M, H], name
    # The ground truth is drawn flat, in the report's very colours (table3.COLORS).
    truth_px = image[v0:v1, middle : left + width]
    assert all((truth_px == COLORS[c]).all(axis=2).sum() > 200 for c in (L, M, H))
    # The learned map is its map_node's, not the ground truth again: its medium band starts
    # ~1 m further along x than the ground truth's (the CNN's band at 4 m, the truth's at 2.5 m).
    scale = info["scale_px_per_m"]
    learned_medium = np.nonzero(learned == M)[1].min()
    truth_medium = np.nonzero(truth == M)[1].min()
    learned_x0 = info["panels_px"]["learned"][0] - left
    truth_x0 = info["panels_px"]["ground_truth"][0] - middle
    shift = ((learned_medium - learned_x0) - (truth_medium - truth_x0)) / scale
    assert 1.0 < shift < 2.0, shift
    # The ground truth's obstacle is drawn dark.
    dark = (np.abs(image[v0:v1, middle:].astype(int) - 60).max(axis=2) < 12).sum()
    assert dark > 50
    # Nothing of the maps between them, where the view is the background.
    gap = image[v0:v1, info["panels_px"]["learned"][2] + 3 : info["panels_px"]["ground_truth"][0] - 3]
    assert gap.size and (np.abs(gap.astype(int) - BACKGROUND).max(axis=2) < 8).mean() > 0.99
    # The legend under the maps: each class's word in its colour; the titles over them: dark text.
    legend = classes[v1 + 5 : top + height]
    assert all((legend == c).sum() > 30 for c in (L, M, H))
    titles = image[top:v0]
    for u0, u1 in ((left, middle), (middle, left + width)):
        assert (titles[:, u0:u1].max(axis=2) < 40).sum() > 100
    # rviz and Xvfb are gone
    assert subprocess.run(["pgrep", "-f", str(tmp_path / "snapshots")], capture_output=True).returncode != 0


# ---- the wiring: map-eval's launch command, the scenario's map stage, the report ------------


def test_launch_command_asks_the_launch_file_for_the_snapshot():
    from ssma_eval.map_replay import launch_command
    from ssma_eval.scenario import launch_arguments

    launch = REPO / "launch" / "map_replay.launch"
    geo = {"cnn": BEV, "combined": BEV}
    plain = launch_command(launch, 1, pathlib.Path("/b.bag"), pathlib.Path("/o/maps"), geo)
    assert not any(a.startswith(("snapshots:=", "ground_truth:=")) for a in plain)
    gt, shots = pathlib.Path("/w/gt/terrain.yaml"), pathlib.Path("/o/snapshots")
    cmd = launch_command(launch, 1, pathlib.Path("/b.bag"), pathlib.Path("/o/maps"), geo, gt, shots)
    assert cmd[: len(plain)] == plain
    assert cmd[len(plain) :] == [
        "snapshots:=true",
        "ground_truth:=/w/gt/terrain.yaml",
        "snapshot_dir:=/o/snapshots",
        "combined_publish_rate:=0.01",  # the markers every 100 s of sim time, and at the end
    ]
    assert {a.split(":=")[0] for a in cmd[4:]} <= launch_arguments(launch)


def test_the_scenario_asks_map_eval_for_the_snapshot_unless_no_snapshots(tmp_path, monkeypatch):
    from ssma_eval.scenario_stages import PipelineConfig, Stages

    monkeypatch.setenv("SSMA_ROOT", str(REPO))
    files = ("worlds/eval-31/collect.bag", "lstm/model/fold_0/checkpoint.pt", "cnn/checkpoint.pt", "ssl/checkpoint.pt")
    for path in files:
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_bytes(b"")
    for snapshots in (True, False):
        stages = Stages(PipelineConfig(snapshots=snapshots), tmp_path)
        seen = []
        monkeypatch.setattr(stages, "command", lambda name, *steps: seen.extend(steps) or True)
        assert stages.map()
        (argv,) = seen
        assert argv[:2] == ["map-eval", str(tmp_path / "worlds" / "eval-31")]
        assert ("--snapshots" in argv) == snapshots


def _report(run_dir):
    from ssma_eval.scenario_report import write_report
    from ssma_eval.scenario_stages import PipelineConfig

    summary = {
        "config": json.loads(json.dumps(PipelineConfig().__dict__)),
        "stages": {},
        "wall_time_s": 1.0,
        "worlds": {},
    }
    return write_report(run_dir, summary).read_text()


def test_report_shows_the_map_snapshot_with_its_caption(tmp_path):
    assert "learned map beside the ground truth" not in _report(tmp_path)
    shots = tmp_path / "map" / "snapshots"
    shots.mkdir(parents=True)
    cv2.imwrite(str(shots / "map_snapshot.png"), np.zeros((4, 4, 3), np.uint8))
    info = {"file": "map_snapshot.png", "complete": True, "blank": False, "area_m": [-49.15, -43.05, 46.15, 39.85]}
    (shots / "snapshots.json").write_text(json.dumps(info))
    (tmp_path / "map" / "table3.json").write_text(json.dumps({"run": "/r/worlds/eval-31"}))
    text = _report(tmp_path)
    assert "## rviz: the learned map beside the ground truth" in text
    assert "![rviz: learned map (combined) beside the ground truth](map/snapshots/map_snapshot.png)" in text
    (caption,) = [line for line in text.splitlines() if line.startswith("*rviz at the end")]
    assert "`eval-31`" in caption and "red low, yellow medium, green high" in caption
    assert "x -49.15 to 46.15 m" in caption and "incomplete" not in caption
    (shots / "snapshots.json").write_text(json.dumps({**info, "complete": False}))
    assert "**The snapshot may be incomplete: rviz had not settled.**" in _report(tmp_path)
    # the drive's snapshots keep their section, and say which palette they are in
    drive = tmp_path / "worlds" / "ssl-21" / "snapshots"
    drive.mkdir(parents=True)
    cv2.imwrite(str(drive / "snapshot_40s.png"), np.zeros((4, 4, 3), np.uint8))
    text = _report(tmp_path)
    assert text.index("the learned map beside") < text.index("## rviz snapshots of the self-supervised drive")
    assert "costmap palette" in text and "![rviz](worlds/ssl-21/snapshots/snapshot_40s.png)" in text
