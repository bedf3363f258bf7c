"""vo_run, the offline visual odometry, on image folders.

A real drive: 20 s of a simulator world collected into a bag (``ssma collect``'s run, on a
master of its own), 150 frames of it exported to the KITTI layout (``ssma_eval.vo_export``),
vo_run over them: a pose per frame at the frames' stamps, in TUM form, starting at the
camera's mount, and the camera moved forward about as far as the ground truth says (within
30 %: accuracy is for the core's own tests). Small synthetic folders: the inputs vo_run
refuses, each with exit status 2 and the error naming it; the mount from --camera-pitch.
"""

from __future__ import annotations

import json
import math
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]
VO_RUN = REPO / "devel" / "lib" / "ssma_vo" / "vo_run"
SIM_NODE = REPO / "devel" / "lib" / "ssma_sim" / "sim_node"

pytestmark = pytest.mark.skipif(not VO_RUN.is_file(), reason="vo_run not built")

#: seed 2 drives off at once (27 m in 20 s, no reset); the stretch starts once it is moving
SEED, DRIVE_S = 2, 20.0
STRETCH_START_S, STRETCH_S = 5.0, 15.0
FRAMES = 150
CAMERA_HEIGHT = 0.95  # m: 0.78 above base_link, which is at the 0.17 m axle
W, H = 320, 240
FX, CX, CY = 277.0, 159.5, 119.5


def run_vo(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([str(VO_RUN), *args], capture_output=True, text=True, timeout=timeout)


def read_tum(path: pathlib.Path) -> np.ndarray:
    """Rows of ``stamp tx ty tz qx qy qz qw``; every line must have exactly those 8 numbers."""
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        fields = line.split()
        assert len(fields) == 8, f"{path}:{n}: {line!r}"
        rows.append([float(f) for f in fields])
    return np.array(rows).reshape(-1, 8)


def rotation(q) -> np.ndarray:
    """3x3 of a quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@pytest.fixture(scope="module")
def drive(tmp_path_factory) -> pathlib.Path:
    """The KITTI folder of 150 frames of a fresh 20 s simulator drive."""
    if not SIM_NODE.is_file() or shutil.which("roslaunch") is None:
        pytest.skip("sim_node not built")
    pytest.importorskip("rosbag")
    from ssma_eval.vo_export import export_bag

    run_dir = tmp_path_factory.mktemp("vo_drive") / "run"
    run_dir.mkdir()
    # In a process of its own: rospy allows one node per process.
    script = (
        "import pathlib, sys\n"
        "from ssma_eval.scenario import ScenarioConfig, collect_run\n"
        "cfg = ScenarioConfig(seed=int(sys.argv[1]), duration=float(sys.argv[2]), snapshots=False)\n"
        "sys.exit(collect_run(cfg, pathlib.Path(sys.argv[3]), show_progress=False, quiet=True)[0])\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script, str(SEED), str(DRIVE_S), str(run_dir)],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    folder = run_dir / "kitti"
    result = export_bag(run_dir / "collect.bag", folder, start=STRETCH_START_S, duration=STRETCH_S)
    assert result.frames == FRAMES and result.skipped == 0
    return folder


def test_a_drive_gives_a_pose_per_frame_that_moves_forward_as_far_as_the_ground_truth(drive, tmp_path):
    out, stats = tmp_path / "traj.txt", tmp_path / "stats.json"
    proc = run_vo(
        "--images",
        str(drive),
        "--camera-height",
        str(CAMERA_HEIGHT),
        "--out",
        str(out),
        "--stats",
        str(stats),
        "--frame-log",
        str(tmp_path / "frames.txt"),
    )
    assert proc.returncode == 0, proc.stderr
    assert "frames" in proc.stdout and "ms a frame" in proc.stdout  # the summary

    traj = read_tum(out)
    times = np.loadtxt(drive / "times.txt")
    assert len(traj) == len(times) == FRAMES
    np.testing.assert_allclose(traj[:, 0], times, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(traj[:, 4:8], axis=1), 1.0, atol=1e-8)
    assert np.all(np.isfinite(traj))

    # The trajectory starts at the camera's mount in base_link (camera.yaml of the export).
    import yaml

    mount = yaml.safe_load((drive / "camera.yaml").read_text())["base_to_camera"]
    np.testing.assert_allclose(traj[0, 1:4], mount["translation"], atol=1e-6)
    np.testing.assert_allclose(rotation(traj[0, 4:8]), rotation(mount["rotation"]), atol=1e-6)

    # Forward (the first frame's optical z) and about as far as the ground truth went.
    gt = read_tum(drive / "groundtruth.txt")
    np.testing.assert_allclose(gt[:, 0], times, atol=1e-9)
    moved = traj[-1, 1:4] - traj[0, 1:4]
    truth = np.linalg.norm(gt[-1, 1:4] - gt[0, 1:4])
    assert truth > 10.0  # the world's drive did go somewhere
    assert (rotation(traj[0, 4:8]).T @ moved)[2] > 0.5 * np.linalg.norm(moved)
    assert abs(np.linalg.norm(moved) - truth) <= 0.3 * truth, (np.linalg.norm(moved), truth)

    figures = json.loads(stats.read_text())
    assert figures["frames"] == FRAMES and (figures["width"], figures["height"]) == (W, H)
    assert sum(figures["status"].values()) == FRAMES
    # --frame-log: a line a frame, its status among the ones the stats count
    rows = [line.split(maxsplit=6) for line in (tmp_path / "frames.txt").read_text().splitlines()[1:]]
    assert [int(r[0]) for r in rows] == list(range(FRAMES))
    np.testing.assert_allclose([float(r[1]) for r in rows], times, atol=1e-9)
    counted = {k: sum(r[2] == k for r in rows) for k in figures["status"]}
    assert counted == figures["status"] and sum(int(r[5]) for r in rows) == figures["keyframes"]
    assert 0 < figures["ms_mean"] <= figures["ms_p95"] <= figures["ms_max"]


# --- small synthetic folders ----------------------------------------------------------


def textured_frame(k: int) -> np.ndarray:
    """A grey frame of smoothed noise, shifted 2 px a frame."""
    import cv2

    rng = np.random.default_rng(7)
    noise = cv2.GaussianBlur(rng.integers(0, 255, (H, W + 40), dtype=np.uint8), (5, 5), 1.5)
    return np.ascontiguousarray(noise[:, 2 * k : 2 * k + W])


def calib_line(n: int, fx: float = FX, numbers: int = 12) -> str:
    p = [fx, 0, CX, 0, 0, FX, CY, 0, 0, 0, 1, 0][:numbers]
    return f"P{n}: " + " ".join(f"{v:.6e}" for v in p) + "\n"


@pytest.fixture
def kitti(tmp_path) -> pathlib.Path:
    """A KITTI folder of 6 grey frames (image_0/, times.txt, calib.txt), no camera.yaml."""
    cv2 = pytest.importorskip("cv2")
    folder = tmp_path / "kitti"
    (folder / "image_0").mkdir(parents=True)
    for k in range(6):
        cv2.imwrite(str(folder / "image_0" / f"{k:06d}.png"), textured_frame(k))
    (folder / "times.txt").write_text("".join(f"{0.1 * k:.6e}\n" for k in range(6)))
    (folder / "calib.txt").write_text("".join(calib_line(n) for n in range(4)))
    return folder


def test_without_camera_yaml_the_mount_is_the_camera_height_and_pitch(kitti, tmp_path):
    out = tmp_path / "traj.txt"
    proc = run_vo("--images", str(kitti), "--camera-height", "1.2", "--camera-pitch", "10", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    traj = read_tum(out)
    np.testing.assert_allclose(traj[:, 0], [0.1 * k for k in range(6)], atol=1e-9)
    # Optical axes in the base frame (x forward, y left, z up): z forward and 10 deg down,
    # x to the right, y down and 10 deg forward.
    p = math.radians(10)
    expected = np.column_stack([[0, -1, 0], [-math.sin(p), 0, -math.cos(p)], [math.cos(p), 0, -math.sin(p)]])
    np.testing.assert_allclose(traj[0, 1:4], [0, 0, 1.2], atol=1e-6)
    np.testing.assert_allclose(rotation(traj[0, 4:8]), expected, atol=1e-6)


def test_a_tum_folder_with_yaml_intrinsics(kitti, tmp_path):
    folder = tmp_path / "tum"
    (folder / "rgb").mkdir(parents=True)
    lines = ["# colour images", "# timestamp filename"]
    for k, png in enumerate(sorted((kitti / "image_0").glob("*.png"))):
        shutil.copy(png, folder / "rgb" / f"{1300000000 + 0.033 * k:.6f}.png")
        lines.append(f"{1300000000 + 0.033 * k:.6f} rgb/{1300000000 + 0.033 * k:.6f}.png")
    (folder / "rgb.txt").write_text("\n".join(lines) + "\n")
    intrinsics = tmp_path / "camera.yaml"
    intrinsics.write_text(f"fx: {FX}\nfy: {FX}\ncx: {CX}\ncy: {CY}\nwidth: {W}\nheight: {H}\n")
    out = tmp_path / "traj.txt"
    proc = run_vo("--images", str(folder), "--camera-height", "1", "--out", str(out))
    assert proc.returncode == 2 and "needs --intrinsics" in proc.stderr
    proc = run_vo(*proc.args[1:], "--intrinsics", str(intrinsics), "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""  # --quiet
    np.testing.assert_allclose(read_tum(out)[:, 0], [1300000000 + 0.033 * k for k in range(6)], atol=1e-6)


def _write(path: pathlib.Path, text: str) -> None:
    path.write_text(text)


BAD_INPUTS = {
    "missing folder": (lambda d: shutil.rmtree(d), "no such folder"),
    "no image folder": (lambda d: shutil.rmtree(d / "image_0"), "no image folder"),
    "no times.txt": (lambda d: (d / "times.txt").unlink(), "times.txt: no such file"),
    "times.txt short": (lambda d: _write(d / "times.txt", "0\n0.1\n0.2\n"), "times.txt: 3 stamps for 6 images"),
    "calib.txt short": (lambda d: _write(d / "calib.txt", calib_line(0, numbers=11)), "P0: expected 12 numbers"),
    "calib.txt no P0": (lambda d: _write(d / "calib.txt", calib_line(2)), "no P0 line"),
    "calib.txt fx < 0": (lambda d: _write(d / "calib.txt", calib_line(0, fx=-5)), "fx must be > 0"),
    "calib.txt word": (lambda d: _write(d / "calib.txt", "P0: 277 0 abc 0 0 277 119.5 0 0 0 1 0\n"), "'abc' is not a"),
    "calib.txt missing": (lambda d: (d / "calib.txt").unlink(), "calib.txt: no such file"),
    "unreadable image": (lambda d: _write(d / "image_0" / "000003.png", "not a png"), "unreadable image"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_a_bad_input_exits_2_naming_it(kitti, tmp_path, case):
    damage, message = BAD_INPUTS[case]
    damage(kitti)
    out = tmp_path / "traj.txt"
    proc = run_vo("--images", str(kitti), "--camera-height", "1", "--out", str(out), "--quiet")
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr
    assert str(kitti) in proc.stderr  # the file or folder at fault, by its path
    assert not out.exists()


def test_16_bit_images_are_refused_by_name(kitti, tmp_path):
    import cv2

    cv2.imwrite(str(kitti / "image_0" / "000000.png"), np.full((H, W), 4000, np.uint16))
    proc = run_vo("--images", str(kitti), "--camera-height", "1", "--out", str(tmp_path / "t.txt"))
    assert proc.returncode == 2 and "000000.png: 16-bit samples" in proc.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (["--images", "X", "--camera-height", "1"], "--out FILE is required"),
        (["--images", "X", "--out", "t.txt"], "--camera-height H is required"),
        (["--images", "X", "--out", "t.txt", "--camera-height", "tall"], "expected a number, got 'tall'"),
        (["--images", "X", "--out", "t.txt", "--scale", "fast"], "--scale: expected ground, wheel, both or none"),
        (["--images", "X", "--out", "t.txt", "--frames", "3"], "unknown option '--frames'"),
    ],
)
def test_bad_arguments_exit_2(args, message):
    proc = run_vo(*args)
    assert proc.returncode == 2 and message in proc.stderr


def test_help_prints_the_usage():
    proc = run_vo("--help")
    assert proc.returncode == 0 and proc.stdout.startswith("usage: vo_run --images DIR")
