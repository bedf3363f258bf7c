#!/usr/bin/env python3
"""rostest: ssl_node survives bad input and time going back, and a respawned ssl_node resumes
its last autosave (issue 16).

Under the test's /clock at real time (fault_helpers.SimClock). The test is the world: TF
map -> base_link driving straight at 3 m/s, a static camera (visual_node_test's), random
camera images at 5 Hz and "high mobility" estimates at 10 Hz (label source as in
ssl_node_test: no LSTM). ssl_node (respawn="true", waiting for the extractor the test
writes) trains its classifier on them. Faults, each counted under its own key: estimates
with NaN, stamped 30 s ago or 30 s ahead; a mis-encoded image, a truncated one, one 30 s
ahead; ROS time jumping back 30 s (as rosbag play --loop does), after which outputs go on;
TF map -> base_link stopping for 2 s (a gap of the pose history, counted) and coming back.
Every output is stamped with a good image's stamp and has finite probabilities on the cells
in view. Then: ~pause, an autosave, SIGKILL by PID; the respawned node loads the autosave
(``~resume``) and its first predictions are the autosaved head's (not a fresh head's, which
are uniform), within RESUME_LIMIT s of wall time of the kill. A checkpoint that cannot be
resumed stops a node by its name instead of being overwritten.
"""

import math
import pathlib
import shutil
import subprocess
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
import torch
from fault_helpers import Diagnostics, Recorder, SimClock, count, kill, node_pid, respawned, start, wall_wait
from geometry_msgs.msg import TransformStamped
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger
from visual_node_test import BEV, F, H, W, camera_tf, image_msg

from ssma_learning.seg_train import load_segmenter, save_segmenter
from ssma_learning.segmentation import MobileNetSegmenter, SegmentationConfig
from ssma_msgs.msg import MobilityEstimate

NODE = "/ssl"
DIAG = "ssma_learning: ssl_node"
SPEED = 3.0  #: m/s of the test's vehicle along map x
TIMEOUT = 60.0  #: s of wall time for an expected count or output
RESUME_LIMIT = 60.0  #: s of wall time from SIGKILL to the respawned node's first resumed prediction


class SslFaultsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("ssl_faults_test")
        cls.clock = SimClock(start=100.0)
        cls.ckpt = pathlib.Path(rospy.get_param(f"{NODE}/checkpoint_path"))
        extractor = pathlib.Path(rospy.get_param(f"{NODE}/extractor"))
        extractor.parent.mkdir(parents=True, exist_ok=True)
        cls.addClassCleanup(shutil.rmtree, extractor.parent, ignore_errors=True)
        torch.manual_seed(0)
        save_segmenter(extractor.with_suffix(".tmp"), MobileNetSegmenter(SegmentationConfig()).eval(), BEV)
        extractor.with_suffix(".tmp").rename(extractor)  # the node's launch-prefix waits for it
        cls.visual = Recorder("/mobility/visual", Image, queue_size=50)
        cls.probs = Recorder("/mobility/visual_probs", Image, queue_size=50)
        cls.bev = Recorder("/mobility/bev", Image, queue_size=50, buff_size=2**22)
        cls.diag = Diagnostics(DIAG)
        cls.image_pub = rospy.Publisher("/camera/image_raw", Image, queue_size=5)
        cls.info_pub = rospy.Publisher("/camera/camera_info", CameraInfo, queue_size=5)
        cls.est_pub = rospy.Publisher("/mobility/proprio", MobilityEstimate, queue_size=50)
        cls.good = set()  # stamps (ns) of the good images
        cls.camera_on, cls.estimates_on, cls.tf_on = threading.Event(), threading.Event(), threading.Event()
        cls.camera_on.set()
        cls.estimates_on.set()
        cls.tf_on.set()
        tf2_ros.StaticTransformBroadcaster().sendTransform(camera_tf())
        for target in (cls.drive, cls.camera, cls.estimates):
            threading.Thread(target=target, daemon=True).start()
        rospy.wait_for_service(f"{NODE}/pause", timeout=180.0)
        cls.call = {s: rospy.ServiceProxy(f"{NODE}/{s}", Trigger) for s in ("pause", "resume", "save")}

    # ---- the world ---------------------------------------------------------------------------

    @classmethod
    def drive(cls):
        br = tf2_ros.TransformBroadcaster()
        while not rospy.is_shutdown():
            if not cls.tf_on.is_set():
                time.sleep(0.02)
                continue
            t = TransformStamped()
            t.header.stamp = cls.clock.stamp()
            t.header.frame_id, t.child_frame_id = "map", "base_link"
            t.transform.translation.x = SPEED * t.header.stamp.to_sec()
            t.transform.rotation.w = 1.0
            br.sendTransform(t)
            time.sleep(0.02)

    @classmethod
    def camera(cls):
        k = 0
        while not rospy.is_shutdown():
            if cls.camera_on.is_set():
                k += 1
                stamp = cls.clock.stamp()
                info = CameraInfo(width=W, height=H, K=[F, 0, W / 2, 0, F, H / 2, 0, 0, 1])
                info.header.stamp, info.header.frame_id = stamp, "camera_optical_frame"
                cls.info_pub.publish(info)
                cls.good.add(stamp.to_nsec())
                cls.image_pub.publish(image_msg(stamp, seed=k % 50))
            time.sleep(0.2)

    @classmethod
    def estimate(cls, stamp, probs=(0.05, 0.05, 0.9), length=1.0):
        t = stamp.to_sec()
        m = MobilityEstimate(label=2, probabilities=list(probs), window_start=t - length, window_end=t)
        m.header.stamp, m.header.frame_id = stamp, "odom"
        cls.est_pub.publish(m)

    @classmethod
    def estimates(cls):
        while not rospy.is_shutdown():
            if cls.estimates_on.is_set():
                cls.estimate(cls.clock.stamp())
            time.sleep(0.1)

    # ---- checks ------------------------------------------------------------------------------

    def wait_diag(self, pred, what, since=-1.0):
        d = self.diag.wait_for(pred, TIMEOUT, since=since)
        self.assertIsNotNone(d, f"{what}: {self.diag.latest()}")
        return d

    def test_1_bad_estimates_are_counted_by_name(self):
        self.wait_diag(lambda v: count(v, "published") > 3, "no predictions")
        before = self.diag.latest()
        stamp = self.clock.stamp
        self.estimate(stamp(), probs=(float("nan"), 0.5, 0.5))
        self.estimate(stamp(-30.0))
        self.estimate(stamp(30.0))
        self.estimate(stamp(), length=float("inf"))
        expected = {"nan_estimate": 2, "estimate_stale_stamp": 1, "estimate_future_stamp": 1}
        self.wait_diag(
            lambda v: all(count(v, k) == count(before, k) + n for k, n in expected.items()), f"expected +{expected}"
        )

    def test_2_bad_images_are_counted_by_name(self):
        self.camera_on.clear()
        wall_wait(lambda: False, 0.5)
        before = self.diag.latest()
        cases = [
            ("wrong_encoding", image_msg(self.clock.stamp(), encoding="16UC3")),
            ("bad_layout", image_msg(self.clock.stamp())),
            ("future_stamp", image_msg(self.clock.stamp(30.0))),
        ]
        cases[1][1].data = cases[1][1].data[:-7]
        for key, msg in cases:  # one at a time: the node keeps only the newest image waiting
            self.image_pub.publish(msg)
            self.wait_diag(lambda v, k=key: count(v, k) == count(before, k) + 1, f"{key} not counted")
        self.camera_on.set()
        self.wait_diag(lambda v: count(v, "published") > count(before, "published") + 2, "no predictions after")

    def test_3_time_jumping_back(self):
        self.wait_diag(lambda v: count(v, "steps") > 0, "no training steps")
        before = self.clock.now()
        self.clock.jump_to(before - 30.0)
        t_jump = time.monotonic()
        d = self.wait_diag(lambda v: count(v, "time_jumped_back") == 1, "the jump is not counted", since=t_jump)
        published = count(d, "published")
        self.wait_diag(lambda v: count(v, "published") > published + 3, "no predictions after the jump")
        new = self.visual.wait(lambda m: m.header.stamp.to_sec() < before - 20.0, TIMEOUT, since=t_jump)
        self.assertIsNotNone(new, "no prediction stamped on the new timeline")

    def test_3b_a_pose_transform_that_stops_and_comes_back(self):
        pid = node_pid(NODE)
        before = self.diag.latest()
        self.tf_on.clear()  # map -> base_link stops for 2 s: the pose history has a gap
        wall_wait(lambda: False, 2.0)
        self.tf_on.set()
        t_back = time.monotonic()
        d = self.wait_diag(lambda v: count(v, "pose_gaps") > count(before, "pose_gaps"), "the gap is not counted")
        # The camera's outputs never needed that transform; the pose history starts afresh and grows.
        self.assertGreater(count(d, "published"), count(before, "published"))
        self.wait_diag(lambda v: count(v, "poses") > 20, "the pose history does not grow again", since=t_back + 1.0)
        self.assertEqual(node_pid(NODE), pid, "ssl_node was restarted")

    def test_4_outputs_are_valid_and_only_from_good_images(self):
        classes = {m.header.stamp.to_nsec(): m for m in self.visual.since()}
        probs = {m.header.stamp.to_nsec(): m for m in self.probs.since()}
        self.assertGreater(len(classes), 10)
        self.assertTrue(set(classes) <= self.good, "an output carries a bad image's stamp")
        for stamp, c in list(classes.items())[-20:]:
            k = np.frombuffer(c.data, np.uint8).reshape(c.height, c.width)
            p = np.frombuffer(probs[stamp].data, "<f4").reshape(c.height, c.width, 3)
            valid = k != 255
            self.assertTrue(np.isfinite(p[valid]).all())
            np.testing.assert_allclose(p[valid].sum(-1), 1.0, atol=1e-4)
            self.assertTrue(np.isnan(p[~valid]).all())

    def test_5_respawned_node_resumes_its_last_autosave(self):
        self.wait_diag(lambda v: count(v, "steps") >= 40, "too few training steps")
        self.estimates_on.clear()  # no labels from now on: the respawned node cannot train
        self.assertTrue(self.call["pause"]().success)
        saves = count(self.diag.latest(), "autosaves")
        t_pause = time.monotonic()
        self.wait_diag(lambda v: count(v, "autosaves") > saves, "no autosave after the pause", since=t_pause)
        saved = load_segmenter(self.ckpt)
        steps = saved.meta["steps"]
        self.assertTrue(saved.meta["self_supervised"])
        self.assertGreater(steps, 0)
        pid, t_kill = kill(NODE)
        new_pid = respawned(NODE, pid, RESUME_LIMIT + 60.0)
        self.assertIsNotNone(new_pid, "ssl_node was not respawned")
        t_new = time.monotonic()  # what arrives from now on is the new node's (the old one's came at once)

        def resumed():
            """The first prediction of the new node, with its BEV (same stamp)."""
            bevs = {m.header.stamp.to_nsec(): m for m in self.bev.since(t_new)}
            for m in self.probs.since(t_new):
                if m.header.stamp.to_nsec() in bevs:
                    return m, bevs[m.header.stamp.to_nsec()]
            return None

        hit = wall_wait(resumed, RESUME_LIMIT + 60.0)
        self.assertIsNotNone(hit, "the respawned node published no prediction")
        probs_msg, bev_msg = hit
        arrival = next(t for t, m in self.probs.msgs if m is probs_msg)
        seconds = arrival - t_kill
        print(
            f"ssl_faults: respawned ssl_node (pid {pid} -> {new_pid}) published its first prediction from the "
            f"autosave ({steps} steps) {seconds:.1f} s (wall) after the SIGKILL",
            flush=True,
        )
        rospy.loginfo("ssl_faults: first resumed prediction %.1f s after the SIGKILL", seconds)
        p = np.frombuffer(probs_msg.data, "<f4").reshape(probs_msg.height, probs_msg.width, 3)
        valid = np.isfinite(p).all(-1)
        self.assertGreater(valid.mean(), 0.3)
        bev = np.frombuffer(bev_msg.data, np.uint8).reshape(bev_msg.height, bev_msg.width, 3)
        expected = saved.model.predict_proba(bev, mirror=True)
        np.testing.assert_allclose(p[valid], expected[valid], atol=1e-4)
        # A fresh head (its classifier starts at zero) predicts 1/3 everywhere: this is the trained one.
        self.assertGreater(np.abs(p[valid] - 1.0 / 3).max(), 5e-3)
        self.assertLessEqual(seconds, RESUME_LIMIT)
        d = self.wait_diag(lambda v: v.get("resumed_from") == str(self.ckpt), "no resumed_from", since=t_kill)
        self.assertEqual(count(d, "resumed_steps"), steps)
        self.assertTrue(math.isfinite(seconds))

    def test_6_a_checkpoint_that_cannot_be_resumed_stops_the_node_by_name(self):
        bad = self.ckpt.with_name("not_a_checkpoint.pt")
        bad.write_bytes(b"not a checkpoint")
        proc = start(
            [
                "rosrun",
                "ssma_learning",
                "ssl_node.py",
                "__name:=bad_resume",
                f"_extractor:={rospy.get_param(f'{NODE}/extractor')}",
                f"_checkpoint_path:={bad}",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        out, _ = proc.communicate(timeout=120)
        self.assertEqual(proc.returncode, 2, out)
        self.assertIn(f"cannot resume (~resume): {bad}", out)
        self.assertEqual(bad.read_bytes(), b"not a checkpoint", "the file was overwritten")


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "ssl_faults", SslFaultsTest, sys.argv)
