#!/usr/bin/env python3
"""rostest: visual_node survives bad input and time going back (issue 16).

Under the test's /clock at 4x real time (fault_helpers.SimClock). In order: a CameraInfo
with NaN intrinsics (ignored), images before the camera's transform exists (skipped), then
the transform; each kind of bad image once or twice (mis-encoded, empty, step or data length
that do not match the size, another size than the CameraInfo, stamped 30 s ago, unset or 30 s
ahead), each counted under its own key before the next goes out (the node keeps only the
newest image waiting); ROS time jumping back 60 s, and an image of the timeline before it;
images that stop and come back. Every output is stamped with a good image's stamp; its
probabilities are finite and sum to 1 on the cells in view and NaN exactly on the others
(class 255), the node's documented "invalid" marker.
"""

import sys
import tempfile
import time
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from fault_helpers import Diagnostics, Recorder, SimClock, count, start, wall_wait
from sensor_msgs.msg import CameraInfo, Image
from visual_node_test import BEV, F, H, W, camera_tf, image_msg

from ssma_learning.seg_train import save_segmenter
from ssma_learning.segmentation import MobileNetSegmenter, SegmentationConfig

DIAG = "ssma_learning: visual_node"
TIMEOUT = 30.0  #: s of wall time for each expected output or count


def info_msg(k=None):
    info = CameraInfo(width=W, height=H, K=k or [F, 0, W / 2, 0, F, H / 2, 0, 0, 1])
    info.header.frame_id = "camera_optical_frame"
    return info


class VisualFaultsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("visual_faults_test")
        cls.clock = SimClock(start=100.0, rate=4.0)
        cls.tmp = tempfile.TemporaryDirectory()
        ckpt = f"{cls.tmp.name}/seg.pt"
        save_segmenter(ckpt, MobileNetSegmenter(SegmentationConfig()).eval(), BEV)
        cls.visual = Recorder("/mobility/visual", Image, queue_size=50)
        cls.probs = Recorder("/mobility/visual_probs", Image, queue_size=50)
        cls.diag = Diagnostics(DIAG)
        cls.image_pub = rospy.Publisher("/camera/image_raw", Image, queue_size=5)
        cls.info_pub = rospy.Publisher("/camera/camera_info", CameraInfo, queue_size=5)
        cls.good, cls.bad = set(), set()  # stamps (ns) of the images sent
        cls.node = start(["rosrun", "ssma_learning", "visual_node.py", "__name:=visual", f"_checkpoint:={ckpt}"])
        assert cls.diag.wait_for(lambda v: True, 90.0), "visual_node did not come up"

    @classmethod
    def tearDownClass(cls):
        cls.node.terminate()
        cls.node.wait(timeout=20)
        cls.tmp.cleanup()

    def send(self, msg, good):
        (self.good if good else self.bad).add(msg.header.stamp.to_nsec())
        self.image_pub.publish(msg)
        return msg.header.stamp

    def send_good(self, timeout=TIMEOUT):
        """A good image; its output (by stamp), or None."""
        stamp = self.send(image_msg(self.clock.stamp(), seed=len(self.good)), True)
        return self.visual.wait(lambda m: m.header.stamp == stamp, timeout)

    def expect(self, key, n):
        d = self.diag.wait_for(lambda v: count(v, key) == n, TIMEOUT)
        self.assertIsNotNone(d, f"{key} != {n}: {self.diag.latest()}")
        return d

    def test_1_bad_camera_info_and_a_missing_transform(self):
        self.info_pub.publish(info_msg(k=[float("nan")] * 9))
        self.expect("bad_camera_info", 1)
        self.send(image_msg(self.clock.stamp()), False)
        self.expect("no_camera_info", 1)
        end = time.monotonic() + TIMEOUT
        while time.monotonic() < end:  # the camera's transform does not exist yet
            info = info_msg()
            info.header.stamp = self.clock.stamp()
            self.info_pub.publish(info)
            self.send(image_msg(self.clock.stamp()), False)
            if self.diag.wait_for(lambda v: count(v, "no_transform") >= 2, 1.0):
                break
        self.assertIsNotNone(self.diag.wait_for(lambda v: count(v, "no_transform") >= 2, 1.0), self.diag.latest())
        tf2_ros.StaticTransformBroadcaster().sendTransform(camera_tf())
        out = None
        while out is None and time.monotonic() < end + TIMEOUT:
            info = info_msg()
            info.header.stamp = self.clock.stamp()
            self.info_pub.publish(info)
            wall_wait(lambda: False, 0.3)
            out = self.send_good(timeout=5.0)
        self.assertIsNotNone(out, f"no output once the transform is there: {self.diag.latest()}")

    def test_2_bad_images_are_counted_by_name(self):
        def image(**fields):
            m = image_msg(self.clock.stamp())
            for k, v in fields.items():
                setattr(m, k, v)
            return m

        stamp = self.clock.stamp
        published = count(self.diag.latest(), "published")
        cases = [
            ("wrong_encoding", lambda: image(encoding="mono16")),
            ("wrong_encoding", lambda: image(encoding="jpeg")),
            ("empty_image", lambda: image(width=0, data=b"")),
            ("bad_layout", lambda: image(data=image_msg(stamp()).data + b"\0" * 10)),  # more than step x height
            ("bad_layout", lambda: image(step=W * 3 - 1)),
            ("size_mismatch", lambda: image(height=H // 2, width=W // 2, step=W // 2 * 3, data=bytes(H * W * 3 // 4))),
            ("stale_stamp", lambda: image_msg(stamp(-30.0))),
            ("stale_stamp", lambda: image_msg(rospy.Time(0))),
            ("future_stamp", lambda: image_msg(stamp(30.0))),
        ]
        seen = {}
        for key, make in cases:
            seen[key] = seen.get(key, 0) + 1
            self.send(make(), False)  # one at a time: the node keeps only the newest image waiting
            self.expect(key, seen[key])
        d = self.expect("published", published)  # none of them segmented
        self.assertEqual((count(d, "max_stamp_age"), count(d, "max_stamp_lead")), (5.0, 1.0))
        self.assertIsNotNone(self.send_good(), f"no output after the bad images: {self.diag.latest()}")
        self.assertIsNone(self.node.poll(), "visual_node died")

    def test_3_time_jumping_back(self):
        before = self.clock.now()
        self.clock.jump_to(before - 60.0)
        t_jump = time.monotonic()
        wall_wait(lambda: False, 0.5)
        self.send(image_msg(rospy.Time.from_sec(before + 0.1)), False)  # from the timeline before the jump
        self.expect("future_stamp", 2)
        self.assertIsNotNone(self.send_good(), "no output after the jump")
        d = self.diag.wait_for(lambda v: count(v, "time_jumped_back") == 1, TIMEOUT, since=t_jump + 1.0)
        self.assertIsNotNone(d, f"no diagnostics after the jump counting it: {self.diag.latest()}")

    def test_4_images_that_stop_and_come_back(self):
        self.assertIsNotNone(self.send_good())
        wall_wait(lambda: False, 3.0)
        for _ in range(3):
            self.assertIsNotNone(self.send_good(), "no output after the images came back")

    def test_5_outputs_are_valid_and_only_from_good_images(self):
        classes = {m.header.stamp.to_nsec(): m for m in self.visual.since()}
        probs = {m.header.stamp.to_nsec(): m for m in self.probs.since()}
        self.assertGreaterEqual(len(classes), 6)
        self.assertTrue(set(classes) <= self.good, "an output carries a bad image's stamp")
        self.assertFalse(set(classes) & self.bad)
        for stamp, c in classes.items():
            self.assertIn(stamp, probs)
            k = np.frombuffer(c.data, np.uint8).reshape(c.height, c.width)
            p = np.frombuffer(probs[stamp].data, "<f4").reshape(c.height, c.width, 3)
            valid = k != 255
            self.assertTrue(0.3 < valid.mean() < 1.0)
            self.assertTrue(np.isfinite(p[valid]).all())
            np.testing.assert_allclose(p[valid].sum(-1), 1.0, atol=1e-4)
            self.assertTrue(np.isnan(p[~valid]).all())
            self.assertTrue(set(np.unique(k).tolist()) <= {0, 1, 2, 255})


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "visual_faults", VisualFaultsTest, sys.argv)
