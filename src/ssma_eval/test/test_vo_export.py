"""Tests of ``ssma vo-export`` on small bags written with the rosbag API."""

import math
import pathlib
import sys

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

rosbag = pytest.importorskip("rosbag")
rospy = pytest.importorskip("rospy")
cv2 = pytest.importorskip("cv2")
nav_msgs = pytest.importorskip("nav_msgs.msg")
sensor_msgs = pytest.importorskip("sensor_msgs.msg")
geometry_msgs = pytest.importorskip("geometry_msgs.msg")
tf2_msgs = pytest.importorskip("tf2_msgs.msg")

from ssma_eval import vo_export  # noqa: E402 - after the skips above
from ssma_eval.vo_export import ExportError, export_bag  # noqa: E402

T0 = 5.0  # s: first ground-truth sample; the vehicle drives along x at 1 m/s from there
YAW_RATE = 0.4  # rad/s, turning left while it drives
GT_END = 6.0  # s: last ground-truth sample (50 Hz)
FRAMES = 11  # 10 Hz, stamped 10 ms after a ground-truth sample; the last after GT_END
W, H = 16, 12
K = (200.0, 0.0, 8.0, 0.0, 210.0, 6.5, 0.0, 0.0, 1.0)
PITCH = 0.0253  # rad: camera_link pitched down about base_link's y
MOUNT_T = (0.6, 0.0, 0.78)
OPTICAL_Q = (0.5, -0.5, 0.5, -0.5)  # camera_link -> camera_optical_frame (z forward, x right)


def frame_stamp(k):
    return T0 + 0.01 + 0.1 * k


def quat_matrix(x, y, z, w):
    """3x3 of a quaternion (written here, not taken from the code under test)."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose(rotation, translation):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation, translation
    return m


def base_pose(t):
    yaw = YAW_RATE * (t - T0)
    return pose(quat_matrix(0, 0, math.sin(yaw / 2), math.cos(yaw / 2)), (t - T0, 0.0, 0.3))


CAMERA_LINK = pose(quat_matrix(0, math.sin(PITCH / 2), 0, math.cos(PITCH / 2)), MOUNT_T)
MOUNT = CAMERA_LINK @ pose(quat_matrix(*OPTICAL_Q), (0, 0, 0))  # camera_optical_frame in base_link


def pixels(k):
    """RGB frame k: red rises along the columns, green with the frame, blue is constant."""
    img = np.empty((H, W, 3), np.uint8)
    img[..., 0] = (np.arange(W) * 15)[None, :]
    img[..., 1] = 20 * k
    img[..., 2] = 200
    return img


def transform(parent, child, xyz, q):
    tf = geometry_msgs.TransformStamped()
    tf.header.frame_id, tf.child_frame_id = parent, child
    tf.transform.translation.x, tf.transform.translation.y, tf.transform.translation.z = xyz
    r = tf.transform.rotation
    r.x, r.y, r.z, r.w = q
    return tf


def write_bag(path, encoding="rgb8", tf_static=True, camera=True):
    stamp0 = rospy.Time.from_sec(T0 - 0.5)
    with rosbag.Bag(str(path), "w") as bag:
        if tf_static:
            pitch_q = (0.0, math.sin(PITCH / 2), 0.0, math.cos(PITCH / 2))
            tfs = tf2_msgs.TFMessage(
                transforms=[
                    transform("map", "odom", (0, 0, 0), (0, 0, 0, 1)),
                    transform("base_link", "camera_link", MOUNT_T, pitch_q),
                    transform("camera_link", "camera_optical_frame", (0, 0, 0), OPTICAL_Q),
                ]
            )
            bag.write("/tf_static", tfs, stamp0)
        info = sensor_msgs.CameraInfo(width=W, height=H, K=K, D=[0.0] * 5, distortion_model="plumb_bob")
        info.header.frame_id = "camera_optical_frame"
        for i in range(round((GT_END - T0) * 50) + 1):
            t = T0 + i / 50
            m = base_pose(t)
            odom = nav_msgs.Odometry(child_frame_id="base_link")
            odom.header.stamp, odom.header.frame_id = rospy.Time.from_sec(t), "odom"
            p, q = odom.pose.pose.position, odom.pose.pose.orientation
            p.x, p.y, p.z = m[:3, 3]
            yaw = YAW_RATE * (t - T0)
            q.z, q.w = math.sin(yaw / 2), math.cos(yaw / 2)
            bag.write("/ground_truth/odom", odom, odom.header.stamp)
        for k in range(FRAMES):
            stamp = rospy.Time.from_sec(frame_stamp(k))
            rgb = pixels(k)
            if encoding == "mono8":
                data, step = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).tobytes(), W
            elif encoding == "bgr8":
                data, step = rgb[..., ::-1].tobytes(), 3 * W
            elif encoding == "rgb8":
                data, step = rgb.tobytes(), 3 * W
            else:  # a 4-channel encoding the exporter does not take
                data, step = bytes(4 * W * H), 4 * W
            image = sensor_msgs.Image(height=H, width=W, encoding=encoding, step=step, data=data)
            image.header.stamp, image.header.frame_id = stamp, "camera_optical_frame"
            if camera:
                bag.write("/camera/image_raw", image, stamp)
                info.header.stamp = stamp
                bag.write("/camera/camera_info", info, stamp)


@pytest.fixture(scope="module")
def bag_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("vo") / "collect.bag"
    write_bag(path)
    return path


def read_tum(path):
    return np.loadtxt(path, ndmin=2)


def test_layout_calibration_times_and_ground_truth(bag_path, tmp_path, capsys):
    out = tmp_path / "kitti"
    assert vo_export.main(["--bag", str(bag_path), "--out", str(out)]) == 0
    assert "1 frames outside the ground truth's span" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "image_0").iterdir()) == [f"{k:06d}.png" for k in range(FRAMES)]
    assert not (out / "image_2").exists()
    assert not [p for p in out.rglob(".*")]  # no temporaries left behind
    grey = cv2.imread(str(out / "image_0" / "000003.png"), cv2.IMREAD_UNCHANGED)
    rgb = pixels(3).astype(float)
    expected = 0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]
    assert grey.shape == (H, W) and np.max(np.abs(grey - expected)) <= 1.0

    times = np.loadtxt(out / "times.txt")
    np.testing.assert_allclose(times, [frame_stamp(k) for k in range(FRAMES)], atol=1e-9)

    lines = (out / "calib.txt").read_text().splitlines()
    assert [line.split(":")[0] for line in lines] == ["P0", "P1", "P2", "P3"]
    for line in lines:
        numbers = [float(v) for v in line.split(":")[1].split()]
        assert numbers == [200.0, 0, 8.0, 0, 0, 210.0, 6.5, 0, 0, 0, 1, 0]
    assert "2.000000000000e+02" in lines[0]

    camera = yaml.safe_load((out / "camera.yaml").read_text())
    assert (camera["fx"], camera["fy"], camera["cx"], camera["cy"]) == (200.0, 210.0, 8.0, 6.5)
    assert (camera["width"], camera["height"]) == (W, H)
    np.testing.assert_allclose(camera["base_to_camera"]["translation"], MOUNT_T, atol=1e-12)
    np.testing.assert_allclose(quat_matrix(*camera["base_to_camera"]["rotation"]), MOUNT[:3, :3], atol=1e-9)
    # The optical axis (z) looks along base_link's x, pitched down; image x is the vehicle's right.
    np.testing.assert_allclose(MOUNT[:3, 2], (math.cos(PITCH), 0, -math.sin(PITCH)), atol=1e-12)
    np.testing.assert_allclose(MOUNT[:3, 0], (0, -1, 0), atol=1e-12)

    base, cam = read_tum(out / "groundtruth_base.txt"), read_tum(out / "groundtruth.txt")
    assert len(base) == len(cam) == FRAMES - 1  # the last frame is after the ground truth ends
    np.testing.assert_allclose(base[:, 0], times[:-1], atol=1e-9)
    np.testing.assert_allclose(cam[:, 0], times[:-1], atol=1e-9)
    for row_base, row_cam, t in zip(base, cam, times, strict=False):
        # Between samples 20 ms apart, 10 ms after one: the pose half-way, by position and by angle.
        want_base, want_cam = base_pose(t), base_pose(t) @ MOUNT
        np.testing.assert_allclose(row_base[1:4], want_base[:3, 3], atol=1e-9)
        np.testing.assert_allclose(quat_matrix(*row_base[4:]), want_base[:3, :3], atol=1e-8)
        np.testing.assert_allclose(row_cam[1:4], want_cam[:3, 3], atol=1e-9)
        np.testing.assert_allclose(quat_matrix(*row_cam[4:]), want_cam[:3, :3], atol=1e-8)
    assert base[3, 1] == pytest.approx(0.31, abs=1e-9)  # 5.31 s: 0.31 m along x


def test_colour_frames_are_bgr_and_a_window_drops_stale_frames(bag_path, tmp_path):
    out = tmp_path / "kitti"
    full = export_bag(bag_path, out, colour=True)
    assert (full.frames, full.groundtruth, full.skipped, full.resets) == (FRAMES, FRAMES - 1, 1, ())
    assert full.groundtruth_span == pytest.approx((T0, GT_END), abs=1e-9)
    bgr = cv2.imread(str(out / "image_2" / "000004.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(bgr, pixels(4)[..., ::-1])
    # The bag starts at T0 - 0.5 (its /tf_static): 0.7 s in for 0.3 s holds frames 5.21 to 5.41.
    part = export_bag(bag_path, out, colour=True, start=0.7, duration=0.3)
    assert (part.frames, part.skipped) == (3, 0)
    np.testing.assert_allclose(np.loadtxt(out / "times.txt"), [5.21, 5.31, 5.41], atol=1e-9)
    assert sorted(p.name for p in (out / "image_2").iterdir()) == ["000000.png", "000001.png", "000002.png"]
    np.testing.assert_array_equal(cv2.imread(str(out / "image_2" / "000000.png")), pixels(2)[..., ::-1])
    assert len(read_tum(out / "groundtruth.txt")) == 3


def test_mono8_and_bgr8_frames_are_read(tmp_path):
    for encoding in ("mono8", "bgr8"):
        path = tmp_path / f"{encoding}.bag"
        write_bag(path, encoding=encoding)
        export_bag(path, tmp_path / encoding, colour=True)
        colour = cv2.imread(str(tmp_path / encoding / "image_2" / "000005.png"), cv2.IMREAD_UNCHANGED)
        grey = cv2.imread(str(tmp_path / encoding / "image_0" / "000005.png"), cv2.IMREAD_UNCHANGED)
        want_grey = cv2.cvtColor(pixels(5), cv2.COLOR_RGB2GRAY)
        assert np.max(np.abs(grey.astype(int) - want_grey)) <= 1
        if encoding == "bgr8":
            np.testing.assert_array_equal(colour, pixels(5)[..., ::-1])
        else:
            np.testing.assert_array_equal(colour, np.repeat(want_grey[..., None], 3, axis=2))


def test_an_unsupported_encoding_is_named(tmp_path, capsys):
    path = tmp_path / "rgba.bag"
    write_bag(path, encoding="rgba8")
    with pytest.raises(ExportError, match=r"frame 0 .*unsupported image encoding 'rgba8'"):
        export_bag(path, tmp_path / "out")
    assert vo_export.main(["--bag", str(path), "--out", str(tmp_path / "out")]) == 1
    assert "rgba8" in capsys.readouterr().err
    assert not (tmp_path / "out" / "times.txt").exists()


def test_missing_camera_topics_or_mount_are_named(tmp_path):
    no_camera, no_tf = tmp_path / "no_camera.bag", tmp_path / "no_tf.bag"
    write_bag(no_camera, camera=False)
    write_bag(no_tf, tf_static=False)
    with pytest.raises(ExportError, match=r"no /camera/image_raw in the bag \(it has /ground_truth/odom, /tf_static\)"):
        export_bag(no_camera, tmp_path / "a")
    with pytest.raises(ExportError, match=r"no /tf_static in the bag"):
        export_bag(no_tf, tmp_path / "b")
    with pytest.raises(ExportError, match=r"no such bag"):
        export_bag(tmp_path / "missing.bag", tmp_path / "c")


def test_interpolation_takes_the_short_way_round_and_skips_outside_stamps():
    # Yaw from 170 deg to -170 deg in 1 s: half-way is 180 deg, not 0 deg.
    yaws = np.radians([170.0, -170.0])
    quats = np.column_stack((np.zeros(2), np.zeros(2), np.sin(yaws / 2), np.cos(yaws / 2)))
    inside, poses = vo_export.interpolate_poses([1.0, 2.0], [[0, 0, 0], [2, 4, 0]], quats, [0.5, 1.5, 1.75, 2.5])
    assert inside.tolist() == [False, True, True, False]
    np.testing.assert_allclose(poses[0][:3, 3], (1, 2, 0), atol=1e-12)
    yaw = np.degrees(np.arctan2(poses[:, 1, 0], poses[:, 0, 0]))
    np.testing.assert_allclose((yaw - [180.0, -175.0] + 180.0) % 360.0 - 180.0, 0.0, atol=1e-9)


def test_resets_are_the_steps_faster_than_the_teleport_speed():
    t = np.arange(6) * 0.1
    x = np.array([0.0, 0.2, 0.4, 30.0, 30.2, 30.2])  # 2 m/s, a 29.6 m reset, then a stop
    assert vo_export.jump_indices(t, np.column_stack((x, 0 * x)), max_speed=10.0).tolist() == [3]
    # 5 cm of slack: a pose stamped with the one before it is not a jump.
    assert vo_export.jump_indices([0.0, 0.0, 0.1], [[0, 0], [0.04, 0], [1.0, 0]], 10.0).tolist() == []
