#!/usr/bin/env python3
"""rostest (system): vo_node on the simulator, the TF it owns, its drift, its bad input.

vo_node.test runs sim_node with publish_ground_truth_tf false, the random-goal driver in
lockstep (seed 6) and vo_node (config/vo.yaml, initial_pose ground_truth: VO's odom is the
ground truth's odom, so the poses compare directly). Checks:

1. /vo/odom at the camera rate (10 Hz of sim time, within 20 %), stamped with the images'
   stamps, in odom -> base_link, with a finite covariance; frames take under MAX_MS on average
   and the worker skips almost none.
2. TF odom -> base_link at a /vo/odom stamp is that message's pose, and every odom -> base_link
   on /tf comes from vo_node; map -> base_link (the lookup ssl_node's pose history makes)
   resolves through it to the same pose. Running ssl_node itself here (torch, online training)
   would take more than this test's CPU; ssl_node.test covers it on the same TF tree.
3. Over DRIVE s of sim time from VO's first frame, at every /vo/odom message, the distance
   between VO's base_link and the ground truth's is below DRIFT_SHARE of the distance driven
   so far plus DRIFT_OFFSET (and the drive is long enough to mean something).
4. /vo/points in odom near the vehicle; the trajectory file holds /vo/odom's poses (TUM).
5. Bad input is dropped and counted by reason on /diagnostics while /vo/odom goes on: an
   image in an unsupported encoding, of the wrong size, stamped before the previous one, a
   vehicle state with a NaN wheel rpm.
6. A malformed parameter (window: -3) stops vo_node at start with exit status 2, naming the key.
"""

import math
import os
import subprocess
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from tf2_msgs.msg import TFMessage

from ssma_msgs.msg import VehicleState

DRIVE = 60.0  #: s of sim time compared with the ground truth
#: Error bound: share of the distance driven + m. A regression bound, not issue 18's target
#: (1 % of the path): this drive (seed 6, lockstep) measured 9.7 % at the end (7.2 m of 74.3 m)
#: on 2026-12-17, and 0.68 m after the first 0.8 m (the wheels' distance while the odometry
#: starts); a pose that stops, or a scale that runs away (50-73 % seen while the ground
#: residuals were in the bundle adjustment), fails it.
DRIFT_SHARE, DRIFT_OFFSET = 0.25, 1.0
MIN_PATH = 20.0  #: m the drive must cover for the drift check to mean something
RATE, RATE_TOLERANCE = 10.0, 0.2  #: Hz of /vo/odom (config/sensors.yaml camera rate), share
#: Mean wall ms per frame: 21-32 ms measured in this test on two loaded cores (the simulator renders
#: and steps beside it); a frame must be done well within the camera's 100 ms period.
MAX_MS = 50.0
MAX_SKIPPED = 0.05  #: share of the frames the worker may skip because it was behind
NODE = "/vo"
DIAG = f"{NODE}: odometry"
TRAJECTORY = os.path.join(os.environ.get("ROS_HOME", "/tmp"), "vo_node_rostest", "trajectory.tum")


def sim_now():
    return rospy.Time.now().to_sec()


def wait_until(pred, wall_timeout, period=0.1):
    end = time.monotonic() + wall_timeout
    while not rospy.is_shutdown() and time.monotonic() < end:
        if pred():
            return True
        time.sleep(period)
    return pred()


def pose_of(p):
    """(position, quaternion xyzw) arrays of a geometry_msgs Pose or Transform."""
    t = p.position if hasattr(p, "position") else p.translation
    q = p.orientation if hasattr(p, "orientation") else p.rotation
    return np.array([t.x, t.y, t.z]), np.array([q.x, q.y, q.z, q.w])


def yaw_of(q):
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def black(width, height, encoding, pixel_bytes, stamp):
    img = Image(width=width, height=height, encoding=encoding, step=pixel_bytes * width)
    img.data = bytes(pixel_bytes * width * height)
    img.header.frame_id, img.header.stamp = "camera_optical_frame", stamp
    return img


class Recorder:
    """Every message of a topic, with the publisher's node name."""

    def __init__(self, topic, msg_type, queue_size=500):
        self.lock = threading.Lock()
        self.msgs = []
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=queue_size, tcp_nodelay=True)

    def _cb(self, msg):
        with self.lock:
            self.msgs.append((msg._connection_header.get("callerid", ""), msg))

    def all(self):
        with self.lock:
            return [m for _, m in self.msgs]

    def with_callers(self):
        with self.lock:
            return list(self.msgs)


class VoNodeTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("vo_node_test")
        # Started first: it runs while the drive does.
        cls.bad = subprocess.Popen(
            ["rosrun", "ssma_vo", "vo_node", "__name:=vo_bad", "_window:=-3"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        cls.odom = Recorder("/vo/odom", Odometry)
        cls.truth = Recorder("/ground_truth/odom", Odometry, queue_size=2000)
        cls.info = Recorder("/camera/camera_info", CameraInfo)
        cls.points = Recorder("/vo/points", PointCloud2, queue_size=5)
        cls.tf = Recorder("/tf", TFMessage, queue_size=2000)
        cls.diag = Recorder("/diagnostics", DiagnosticArray)
        cls.tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(300.0))
        cls.tf_listener = tf2_ros.TransformListener(cls.tf_buffer)
        assert wait_until(lambda: sim_now() > 0.0, 60.0), "no /clock from the simulator"
        assert wait_until(lambda: cls.odom.all(), 60.0), "no /vo/odom"
        cls.t_start = cls.odom.all()[0].header.stamp.to_sec()

    @classmethod
    def tearDownClass(cls):
        if cls.bad.poll() is None:
            cls.bad.kill()

    def wait_sim(self, until):
        # At most 4 wall-s per sim-s: a simulator slower than that fails the test rather than hang it.
        ok = wait_until(lambda: sim_now() >= until, 30.0 + 4.0 * max(0.0, until - sim_now()))
        self.assertTrue(ok, f"sim time {sim_now():.1f} s did not reach {until:.1f} s")

    def diagnostics(self):
        for msg in reversed(self.diag.all()):
            for s in msg.status:
                if s.name == DIAG:
                    return s, {kv.key: kv.value for kv in s.values}
        return None, {}

    def test_1_odom_at_the_camera_rate(self):
        self.wait_sim(self.t_start + 11.0)
        msgs = self.odom.all()
        t0, t1 = self.t_start + 1.0, self.t_start + 10.0
        n = sum(1 for m in msgs if t0 < m.header.stamp.to_sec() <= t1)
        rate = n / (t1 - t0)
        rospy.loginfo("vo_node_test: /vo/odom at %.2f Hz", rate)
        self.assertAlmostEqual(rate, RATE, delta=RATE_TOLERANCE * RATE, msg=f"/vo/odom at {rate:.2f} Hz")
        camera_stamps = {(m.header.stamp.secs, m.header.stamp.nsecs) for m in self.info.all()}
        for m in msgs:
            self.assertEqual((m.header.frame_id, m.child_frame_id), ("odom", "base_link"))
            stamp = (m.header.stamp.secs, m.header.stamp.nsecs)
            self.assertIn(stamp, camera_stamps, "a /vo/odom stamp that is no image's")
            cov = np.array(m.pose.covariance).reshape(6, 6)
            self.assertTrue(np.all(np.isfinite(cov)) and np.all(np.diag(cov) > 0.0), cov)
        status, values = self.diagnostics()
        self.assertIsNotNone(status, "no diagnostics from vo_node")
        for key in ("tracking state", "frames", "tracking losses", "reinitialisations", "lost frames"):
            self.assertIn(key, values)
        ms = float(values["ms per frame mean"])
        skipped = int(values.get("dropped skipped behind", "0"))
        rospy.loginfo("vo_node_test: %.1f ms per frame, %d frames skipped behind", ms, skipped)
        self.assertLess(ms, MAX_MS)
        self.assertLessEqual(skipped, MAX_SKIPPED * int(values["frames"]), values)

    def test_2_tf_is_vo_alone(self):
        self.wait_sim(self.t_start + 15.0)
        msg = self.odom.all()[-20]  # 2 s old: its transform has surely arrived
        p, q = pose_of(msg.pose.pose)
        tf = self.tf_buffer.lookup_transform("odom", "base_link", msg.header.stamp, rospy.Duration(1.0))
        tp, tq = pose_of(tf.transform)
        np.testing.assert_allclose(tp, p, atol=1e-9)
        np.testing.assert_allclose(abs(np.dot(tq, q)), 1.0, atol=1e-9)
        # The simulator's map -> odom is the identity: map -> base_link is VO's pose.
        tf = self.tf_buffer.lookup_transform("map", "base_link", msg.header.stamp, rospy.Duration(1.0))
        tp, tq = pose_of(tf.transform)
        np.testing.assert_allclose(tp, p, atol=1e-6)
        np.testing.assert_allclose(abs(np.dot(tq, q)), 1.0, atol=1e-6)
        publishers = {}
        for caller, m in self.tf.with_callers():
            for t in m.transforms:
                if t.header.frame_id.lstrip("/") == "odom" and t.child_frame_id.lstrip("/") == "base_link":
                    publishers[caller] = publishers.get(caller, 0) + 1
        self.assertEqual(set(publishers), {NODE}, f"odom -> base_link from {publishers}")
        self.assertGreaterEqual(publishers[NODE], 0.9 * len(self.odom.all()), publishers)

    def test_3_drift_within_bound(self):
        self.wait_sim(self.t_start + DRIVE + 0.5)
        truth = sorted((m.header.stamp.to_sec(), *pose_of(m.pose.pose)) for m in self.truth.all())
        tt = np.array([t[0] for t in truth])
        tp = np.array([t[1] for t in truth])
        odom = [m for m in self.odom.all() if m.header.stamp.to_sec() <= self.t_start + DRIVE]
        vt = np.array([m.header.stamp.to_sec() for m in odom])
        vp = np.array([pose_of(m.pose.pose)[0] for m in odom])
        inside = (vt >= tt[0]) & (vt <= tt[-1])
        vt, vp = vt[inside], vp[inside]
        gp = np.stack([np.interp(vt, tt, tp[:, i]) for i in range(3)], axis=1)
        # Distance driven: the ground truth's path (50 Hz) from VO's first frame.
        seg = np.linalg.norm(np.diff(tp, axis=0), axis=1)
        along = np.concatenate([[0.0], np.cumsum(seg)])
        driven = np.interp(vt, tt, along) - np.interp(vt[0], tt, along)
        error = np.linalg.norm(vp - gp, axis=1)
        bound = DRIFT_SHARE * driven + DRIFT_OFFSET
        worst = int(np.argmax(error - bound))
        # For whoever tunes the odometry: where the error comes from (heading, scale).
        truth_yaw = np.unwrap([yaw_of(t[2]) for t in truth])
        odom_yaw = np.unwrap([yaw_of(pose_of(m.pose.pose)[1]) for m in odom])[inside]
        yaw_error = np.degrees(odom_yaw - np.interp(vt, tt, truth_yaw))
        marks = (10.0, 30.0, DRIVE)
        at = [int(np.searchsorted(vt, vt[0] + s, side="right")) - 1 for s in marks]
        scale = np.sum(np.linalg.norm(np.diff(vp, axis=0), axis=1)) / max(driven[-1], 1e-9)
        figures = (
            f"{len(vt)} poses over {vt[-1] - vt[0]:.1f} s, {driven[-1]:.1f} m driven; final error {error[-1]:.2f} m "
            f"({100 * error[-1] / max(driven[-1], 1e-9):.1f} %), max {error.max():.2f} m; worst against the bound: "
            f"{error[worst]:.2f} m at {driven[worst]:.1f} m (bound {bound[worst]:.2f} m); error at "
            + "/".join(f"{m:g}" for m in marks)
            + " s "
            + "/".join(f"{error[i]:.2f}" for i in at)
            + " m, yaw error "
            + "/".join(f"{yaw_error[i]:.1f}" for i in at)
            + f" deg; VO path / driven {scale:.3f}"
        )
        _, values = self.diagnostics()
        figures += "; vo_node: " + ", ".join(f"{k} {v}" for k, v in values.items() if not k.startswith("dropped "))
        rospy.loginfo("vo_node_test: drift: %s", figures)
        print(f"vo_node_test drift: {figures}", flush=True)
        self.assertGreater(vt[-1] - vt[0], 0.9 * DRIVE, figures)
        self.assertGreater(driven[-1], MIN_PATH, "the drive is too short to measure drift: " + figures)
        self.assertTrue(np.all(error < bound), figures)

    def test_4_points_and_trajectory(self):
        clouds = self.points.all()
        self.assertTrue(clouds, "no /vo/points")
        cloud = clouds[-1]
        self.assertEqual(cloud.header.frame_id, "odom")
        fields = [(f.name, f.offset, f.datatype) for f in cloud.fields[:3]]
        self.assertEqual(fields, [(n, 4 * i, PointField.FLOAT32) for i, n in enumerate("xyz")])
        xyz = np.frombuffer(bytes(cloud.data), dtype=np.float32).reshape(-1, cloud.point_step // 4)[:, :3]
        self.assertGreater(len(xyz), 20)
        self.assertTrue(np.all(np.isfinite(xyz)))
        # In odom: seen from VO's base_link at the cloud's stamp, the local map lies ahead, nearer
        # than the renderer's far clip (config/sensors.yaml: 120 m; VO's scale error aside).
        at = min(self.odom.all(), key=lambda m: abs((m.header.stamp - cloud.header.stamp).to_sec()))
        p, q = pose_of(at.pose.pose)
        x, y, z, w = q
        rotation = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        in_base = (xyz - p) @ rotation
        self.assertGreater(np.median(in_base[:, 0]), 0.0, "the local map is not ahead of the vehicle")
        self.assertLess(np.median(np.linalg.norm(in_base, axis=1)), 120.0, "the local map is not around the vehicle")

        self.assertTrue(wait_until(lambda: os.path.exists(TRAJECTORY), 10.0), TRAJECTORY)
        rows = np.loadtxt(TRAJECTORY, ndmin=2)
        self.assertEqual(rows.shape[1], 8)
        self.assertTrue(np.all(np.diff(rows[:, 0]) > 0))
        odom = {round(m.header.stamp.to_sec(), 6): m for m in self.odom.all()}
        # Rewritten every 5 wall-s (config/vo.yaml trajectory_period): most of the drive is in it.
        self.assertGreater(len(rows), 0.7 * DRIVE * RATE)
        for row in rows[:: max(1, len(rows) // 20)]:
            m = odom.get(round(row[0], 6))
            self.assertIsNotNone(m, f"trajectory stamp {row[0]} is no /vo/odom stamp")
            p, q = pose_of(m.pose.pose)
            np.testing.assert_allclose(row[1:4], p, atol=1e-4)
            np.testing.assert_allclose(abs(np.dot(row[4:8], q)), 1.0, atol=1e-4)

    def test_5_bad_input_is_counted(self):
        images = rospy.Publisher("/camera/image_raw", Image, queue_size=10)
        states = rospy.Publisher("/vehicle/state", VehicleState, queue_size=10)
        self.assertTrue(wait_until(lambda: images.get_num_connections() > 0 and states.get_num_connections() > 0, 10.0))
        _, before = self.diagnostics()
        n_before = len(self.odom.all())
        info = self.info.all()[-1]
        w, h = info.width, info.height
        cases = [
            ("unsupported encoding", black(w, h, "16UC1", 2, rospy.Time.now())),
            ("size mismatch", black(w // 2, h // 2, "rgb8", 3, rospy.Time.now())),
            ("stamp not increasing", black(w, h, "rgb8", 3, rospy.Time(1.0))),
        ]
        for _, img in cases:
            images.publish(img)
        state = VehicleState(wheel_rpm=[float("nan"), 0.0, 0.0, 0.0])
        state.header.stamp = rospy.Time.now()
        states.publish(state)
        reasons = [r for r, _ in cases] + ["wheel speed not finite"]

        def counted():
            _, now = self.diagnostics()
            return all(int(now.get(f"dropped {r}", 0)) > int(before.get(f"dropped {r}", 0)) for r in reasons)

        self.assertTrue(wait_until(counted, 20.0), f"before {before}, after {self.diagnostics()[1]}")
        self.assertTrue(wait_until(lambda: len(self.odom.all()) >= n_before + 20, 30.0), "/vo/odom stopped")

    def test_6_bad_parameter_stops_the_node(self):
        try:
            out, _ = self.bad.communicate(timeout=60.0)
        except subprocess.TimeoutExpired:
            self.bad.kill()
            self.fail("vo_node with window: -3 is still running")
        self.assertEqual(self.bad.returncode, 2, out)
        self.assertIn("/vo_bad/window: -3", out)


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "vo_node", VoNodeTest, sys.argv)
