#!/usr/bin/env python3
"""rostest: visual_node's BEV, class and probability images, bad input, bad parameters."""

import math
import subprocess
import tempfile
import threading
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import MapMetaData
from sensor_msgs.msg import CameraInfo, Image

from ssma_learning.bev import BevConfig, BevProjector
from ssma_learning.ros.bag_source import transform_matrix
from ssma_learning.seg_train import load_segmenter, save_segmenter
from ssma_learning.segmentation import MobileNetSegmenter, SegmentationConfig

W, H, F = 320, 240, 200.0
BEV = BevConfig(length=6.4, width=6.4, resolution=0.1)  # 64x64 cells: quick on a shared CPU


class Last:
    def __init__(self, topic, msg_type):
        self.lock = threading.Lock()
        self.msgs = []
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=50)

    def _cb(self, msg):
        with self.lock:
            self.msgs.append(msg)

    def wait(self, pred, timeout):
        end = rospy.get_time() + timeout
        while rospy.get_time() < end and not rospy.is_shutdown():
            with self.lock:
                hit = [m for m in self.msgs if pred(m)]
            if hit:
                return hit[-1]
            rospy.sleep(0.05)
        return None


def camera_tf():
    # Camera 1.2 m above base_link, 0.3 m ahead, pitched 30 degrees down; optical z forward.
    t = TransformStamped()
    t.header.stamp = rospy.Time.now()
    t.header.frame_id, t.child_frame_id = "base_link", "camera_optical_frame"
    t.transform.translation.x, t.transform.translation.z = 0.3, 1.2
    pitch = math.radians(30)
    # R = Ry(pitch) * R_base_optical with R_base_optical = [[0,0,1],[-1,0,0],[0,-1,0]]
    r = np.array([[math.cos(pitch), 0, math.sin(pitch)], [0, 1, 0], [-math.sin(pitch), 0, math.cos(pitch)]])
    r = r @ np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]])
    w = math.sqrt(max(0.0, 1 + np.trace(r))) / 2
    t.transform.rotation.w = w
    t.transform.rotation.x = (r[2, 1] - r[1, 2]) / (4 * w)
    t.transform.rotation.y = (r[0, 2] - r[2, 0]) / (4 * w)
    t.transform.rotation.z = (r[1, 0] - r[0, 1]) / (4 * w)
    return t


def image_msg(stamp, encoding="rgb8", seed=0):
    img = np.random.default_rng(seed).integers(0, 255, (H, W, 3), dtype=np.uint8)
    m = Image(height=H, width=W, encoding=encoding, step=W * 3, data=img.tobytes())
    m.header.stamp, m.header.frame_id = stamp, "camera_optical_frame"
    return m


class VisualNodeTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("visual_node_test")
        cls.tmp = tempfile.TemporaryDirectory()
        cls.ckpt = f"{cls.tmp.name}/seg.pt"
        save_segmenter(cls.ckpt, MobileNetSegmenter(SegmentationConfig()).eval(), BEV)
        cls.bev = Last("/mobility/bev", Image)
        cls.visual = Last("/mobility/visual", Image)
        cls.probs = Last("/mobility/visual_probs", Image)
        cls.diag = Last("/diagnostics", DiagnosticArray)
        cls.geometry = Last("/mobility/visual_geometry", MapMetaData)
        cls.image_pub = rospy.Publisher("/camera/image_raw", Image, queue_size=5)
        cls.info_pub = rospy.Publisher("/camera/camera_info", CameraInfo, queue_size=5)
        # rostest names this test process after test-name (visual_node): the node under test gets another name.
        cls.node = subprocess.Popen(
            ["rosrun", "ssma_learning", "visual_node.py", "__name:=visual", f"_checkpoint:={cls.ckpt}"]
        )
        cls.diag.wait(lambda m: any(s.name == "ssma_learning: visual_node" for s in m.status), 60.0)

    @classmethod
    def tearDownClass(cls):
        cls.node.terminate()
        cls.node.wait(timeout=20)
        cls.tmp.cleanup()

    def counts(self):
        msg = self.diag.msgs[-1] if self.diag.msgs else None
        for s in msg.status if msg else []:
            if s.name == "ssma_learning: visual_node":
                return {kv.key: kv.value for kv in s.values}
        return {}

    def test_1_image_before_camera_info_is_counted(self):
        self.image_pub.publish(image_msg(rospy.Time.now()))
        got = self.diag.wait(
            lambda m: int({kv.key: kv.value for s in m.status for kv in s.values}.get("no_camera_info", "0")) >= 1, 10.0
        )
        self.assertIsNotNone(got, self.counts())

    def test_2_bev_and_classes(self):
        tf2_ros.StaticTransformBroadcaster().sendTransform(camera_tf())
        info = CameraInfo(width=W, height=H, K=[F, 0, W / 2, 0, F, H / 2, 0, 0, 1])
        info.header.frame_id = "camera_optical_frame"
        end = rospy.get_time() + 30.0
        out = None
        while out is None and rospy.get_time() < end:
            info.header.stamp = rospy.Time.now()
            self.info_pub.publish(info)
            rospy.sleep(0.2)
            stamp = rospy.Time.now()  # within the node's ~max_stamp_age / ~max_stamp_lead of its clock
            self.image_pub.publish(image_msg(stamp))
            out = self.visual.wait(lambda m, s=stamp: m.header.stamp == s, 1.0)
        self.assertIsNotNone(out, f"no /mobility/visual for the image; diagnostics {self.counts()}")
        self.assertEqual((out.height, out.width, out.encoding, out.header.frame_id), (64, 64, "mono8", "base_link"))
        classes = np.frombuffer(out.data, np.uint8).reshape(64, 64)
        self.assertTrue(set(np.unique(classes).tolist()) <= {0, 1, 2, 255})
        bev = self.bev.wait(lambda m: m.header.stamp == stamp, 5.0)
        self.assertEqual((bev.height, bev.width, bev.encoding, bev.header.frame_id), (64, 64, "rgb8", "base_link"))
        probs = self.probs.wait(lambda m: m.header.stamp == stamp, 5.0)
        self.assertEqual((probs.encoding, probs.step), ("32FC3", 64 * 12))
        p = np.frombuffer(probs.data, "<f4").reshape(64, 64, 3)
        valid = classes != 255
        # The cells in view are exactly those the projector (same camera, ground_z -0.17) finds.
        K = np.array(info.K).reshape(3, 3)
        expected = BevProjector(
            K, transform_matrix(camera_tf().transform), (W, H), BEV, ground_z=-0.17
        ).pixel_of_cells()[2]
        np.testing.assert_array_equal(valid, expected)
        self.assertTrue(0.3 < valid.mean() < 1.0, valid.mean())
        np.testing.assert_allclose(p[valid].sum(-1), 1.0, atol=1e-4)
        self.assertTrue(np.isnan(p[~valid]).all())
        np.testing.assert_array_equal(p[valid].argmax(-1), classes[valid])
        # The probabilities are the checkpoint's on the published BEV, averaged with its mirror.
        model = load_segmenter(self.ckpt).model
        bev_img = np.frombuffer(bev.data, np.uint8).reshape(64, 64, 3)
        np.testing.assert_allclose(p[valid], model.predict_proba(bev_img, mirror=True)[valid], atol=1e-5)
        self.assertGreater(np.abs(p[valid] - model.predict_proba(bev_img, mirror=False)[valid]).max(), 1e-4)
        # The grid travels with the images: map_node places them with this (BevGrid's numbers).
        g = self.geometry.wait(lambda m: True, 5.0)
        self.assertIsNotNone(g, "no latched /mobility/visual_geometry")
        self.assertEqual((g.width, g.height), (64, 64))
        self.assertAlmostEqual(g.resolution, 0.1, places=6)
        o = g.origin.position
        self.assertAlmostEqual(o.x, BEV.x_min, places=6)
        self.assertAlmostEqual(o.y, -3.2, places=6)  # the grid is centred on base_link's x axis
        self.assertAlmostEqual(o.z, -0.17, places=6)

    def test_3_wrong_encoding_is_counted_and_the_node_lives(self):
        for _ in range(3):
            self.image_pub.publish(image_msg(rospy.Time.now(), encoding="mono16"))
            rospy.sleep(0.1)
        got = self.diag.wait(
            lambda m: int({kv.key: kv.value for s in m.status for kv in s.values}.get("wrong_encoding", "0")) >= 3, 10.0
        )
        self.assertIsNotNone(got, self.counts())
        empty = Image(encoding="rgb8")
        empty.header.stamp = rospy.Time.now()
        self.image_pub.publish(empty)
        # Counted before the next image goes out: the node keeps only the newest image waiting
        # (a fresh-clone CI run lost the empty one to the good one published right after it).
        got = self.diag.wait(
            lambda m: int({kv.key: kv.value for s in m.status for kv in s.values}.get("empty_image", "0")) >= 1, 10.0
        )
        self.assertIsNotNone(got, self.counts())
        stamp = rospy.Time.now()
        self.image_pub.publish(image_msg(stamp, encoding="bgr8", seed=2))
        self.assertIsNotNone(self.visual.wait(lambda m: m.header.stamp == stamp, 10.0), self.counts())
        self.assertIsNone(self.node.poll())

    def test_4_missing_checkpoint_is_refused_by_name(self):
        proc = subprocess.run(
            ["rosrun", "ssma_learning", "visual_node.py", "__name:=bad_visual", "_checkpoint:=/nonexistent/seg.pt"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        self.assertNotEqual(proc.returncode, 0)
        self.assertIn("/nonexistent/seg.pt", proc.stdout + proc.stderr)
        proc = subprocess.run(
            [
                "rosrun",
                "ssma_learning",
                "visual_node.py",
                "__name:=bad_visual2",
                f"_checkpoint:={self.ckpt}",
                "_bev/resolution:=-1.0",
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        self.assertNotEqual(proc.returncode, 0)
        self.assertIn("bev/resolution", proc.stdout + proc.stderr)
        proc = subprocess.run(
            [
                "rosrun",
                "ssma_learning",
                "visual_node.py",
                "__name:=bad_visual3",
                f"_checkpoint:={self.ckpt}",
                "_mirror_average:=sometimes",
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        self.assertNotEqual(proc.returncode, 0)
        self.assertIn("mirror_average", proc.stdout + proc.stderr)


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "visual_node", VisualNodeTest)
