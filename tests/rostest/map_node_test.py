#!/usr/bin/env python3
"""rostest: map_node fuses estimates and a cloud into grids and markers, saves, clears, counts skips."""

import math
import os
import shutil
import subprocess
import sys
import threading
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import MapMetaData, OccupancyGrid
from sensor_msgs.msg import Image, PointCloud2, PointField
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ssma_msgs.msg import MobilityEstimate

TIMEOUT = 20.0  # s of wall time for each expected output
NAN_POINTS = 41


class Latest:
    """Keeps the last message of a topic."""

    def __init__(self, topic, msg_type):
        self.lock = threading.Lock()
        self.msg = None
        self.all = []
        rospy.Subscriber(topic, msg_type, self._cb, queue_size=50)

    def _cb(self, msg):
        with self.lock:
            self.msg = msg
            self.all.append(msg)

    def wait(self, predicate, timeout=TIMEOUT):
        deadline = rospy.get_time() + timeout
        while rospy.get_time() < deadline and not rospy.is_shutdown():
            with self.lock:
                if self.msg is not None and predicate(self.msg):
                    return self.msg
            rospy.sleep(0.05)
        return None


def cell(grid, x, y):
    """Value of the grid cell containing (x, y); None outside."""
    info = grid.info
    col = int(math.floor((x - info.origin.position.x) / info.resolution))
    row = int(math.floor((y - info.origin.position.y) / info.resolution))
    if not (0 <= col < info.width and 0 <= row < info.height):
        return None
    return grid.data[row * info.width + col]


def diag_value(msg, key):
    for s in msg.status:
        if s.name == "/map: inputs":
            for kv in s.values:
                if kv.key == key:
                    return float(kv.value)
    return None


def transform(parent, child, x, y, z):
    t = TransformStamped()
    t.header.stamp = rospy.Time.now()
    t.header.frame_id = parent
    t.child_frame_id = child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = x, y, z
    t.transform.rotation.w = 1.0
    return t


def estimate(frame, x, y, z, probs):
    m = MobilityEstimate()
    m.header.stamp = rospy.Time.now()
    m.header.frame_id = frame
    m.probabilities = probs
    m.label = int(np.argmax(probs))
    m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z
    m.pose.orientation.w = 1.0
    return m


def ground_cloud():
    """Flat ground 1.45 m below the camera frame, 4 m x 4 m ahead, with NaN points mixed in."""
    xs, ys = np.meshgrid(np.arange(0.05, 4.0, 0.1), np.arange(-1.95, 2.0, 0.1))
    pts = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, -1.45)], axis=1).astype(np.float32)
    nan = np.full((NAN_POINTS, 3), np.nan, dtype=np.float32)
    pts = np.concatenate([pts[:800], nan, pts[800:]])
    msg = PointCloud2()
    msg.header.stamp = rospy.Time.now()
    msg.header.frame_id = "camera"
    msg.height, msg.width = 1, len(pts)
    msg.fields = [PointField(n, 4 * i, PointField.FLOAT32, 1) for i, n in enumerate("xyz")]
    msg.is_bigendian = False
    msg.point_step, msg.row_step = 12, 12 * len(pts)
    msg.is_dense = False
    msg.data = pts.tobytes()
    return msg, len(pts) - NAN_POINTS


class MapNodeTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("map_node_test")
        cls.grid = Latest("/mobility/grid", OccupancyGrid)
        cls.cost = Latest("/mobility/costmap", OccupancyGrid)
        cls.markers = Latest("/mobility/markers", MarkerArray)
        cls.diag = Latest("/diagnostics", DiagnosticArray)
        cls.tf = tf2_ros.StaticTransformBroadcaster()
        cls.tf.sendTransform([transform("map", "odom", 10.0, 0.0, 0.0), transform("map", "camera", 0.0, 0.0, 1.5)])
        cls.proprio = rospy.Publisher("/mobility/proprio", MobilityEstimate, queue_size=20)
        cls.cloud = rospy.Publisher("/vo/points", PointCloud2, queue_size=2)
        cls.visual = rospy.Publisher("/mobility/visual_probs", Image, queue_size=2)
        cls.geometry = rospy.Publisher("/mobility/visual_geometry", MapMetaData, queue_size=2, latch=True)
        rospy.wait_for_service("/map/save_map", timeout=60.0)
        deadline = rospy.get_time() + 20.0
        while (
            min(p.get_num_connections() for p in (cls.proprio, cls.cloud, cls.visual, cls.geometry)) == 0
            and rospy.get_time() < deadline
        ):
            rospy.sleep(0.05)
        cls.map_path = rospy.get_param("/map/map_path")
        shutil.rmtree(os.path.dirname(cls.map_path), ignore_errors=True)

    def test_1_fuses_estimates_and_cloud(self):
        msg, finite = ground_cloud()
        self.cloud.publish(msg)
        for _ in range(3):
            self.proprio.publish(estimate("map", 2.0, 0.0, 0.17, [0.8, 0.1, 0.1]))
            self.proprio.publish(estimate("odom", 0.0, 5.0, 0.17, [0.05, 0.15, 0.8]))  # map (10, 5)
            rospy.sleep(0.1)
        g = self.grid.wait(lambda m: cell(m, 2.0, 0.0) == 0 and cell(m, 10.0, 5.0) == 2)
        self.assertIsNotNone(g, "no /mobility/grid with low at (2, 0) and high at (10, 5)")
        self.assertEqual(g.header.frame_id, "map")
        self.assertAlmostEqual(g.info.resolution, 0.25, places=5)
        self.assertEqual(cell(g, 6.0, 2.5), -1, "between the two footprints nothing is explored")
        c = self.cost.wait(lambda m: cell(m, 10.0, 5.0) is not None and m.header.stamp == g.header.stamp)
        self.assertIsNotNone(c, "no /mobility/costmap matching the grid")
        self.assertGreaterEqual(cell(c, 2.0, 0.0), 80)
        self.assertLessEqual(cell(c, 10.0, 5.0), 15)
        self.assertEqual(cell(c, 6.0, 2.5), -1)
        m = self.markers.wait(
            lambda a: len(a.markers) == 3 and len(a.markers[0].points) > 50 and len(a.markers[2].points) > 50
        )
        self.assertIsNotNone(m, "no red and green cubes on /mobility/markers")
        self.assertGreater(m.markers[0].color.r, 0.8)  # low: red
        self.assertGreater(m.markers[2].color.g, 0.6)  # high: green
        self.assertLess(m.markers[2].color.r, 0.3)
        d = self.diag.wait(lambda a: diag_value(a, "points inserted") == finite)
        self.assertIsNotNone(d, "diagnostics do not count the cloud's finite points")
        self.assertEqual(diag_value(d, "points dropped non-finite"), NAN_POINTS)
        self.assertEqual(diag_value(d, "cloud used"), 1)

    def test_1b_visual_probabilities_land_in_the_bev_frame(self):
        # 40 x 80 pixels at 0.05 m, BEV x in [2, 4], y in [-2, 2] of the frame "odom", i.e. map
        # x in [12, 14]; the left half (y > 0) medium, the right high.
        probs = np.zeros((40, 80, 3), dtype=np.float32)
        probs[:, :40] = [0.1, 0.8, 0.1]
        probs[:, 40:] = [0.1, 0.1, 0.8]
        probs[0, 0] = np.nan  # not observed
        img = Image()
        img.header.stamp = rospy.Time.now()
        img.header.frame_id = "odom"
        img.height, img.width = 40, 80
        img.encoding = "32FC3"
        img.is_bigendian = 0
        img.step = 80 * 12
        img.data = probs.tobytes()
        # Before its geometry (config/map.yaml has no visual/) an image has no place: skipped.
        self.visual.publish(img)
        d = self.diag.wait(lambda a: diag_value(a, "visual skipped no geometry") == 1)
        self.assertIsNotNone(d, "a BEV without geometry is not counted as skipped")
        self.assertEqual(diag_value(d, "visual used"), 0)
        geometry = MapMetaData(resolution=0.05, width=80, height=40)
        geometry.origin.position.x, geometry.origin.position.y = 2.0, -2.0
        geometry.origin.orientation.w = 1.0
        self.geometry.publish(geometry)
        self.assertIsNotNone(self.diag.wait(lambda a: diag_value(a, "visual geometry received") == 1))
        img.header.stamp = rospy.Time.now()
        self.visual.publish(img)
        g = self.grid.wait(lambda m: cell(m, 13.0, 1.0) == 1 and cell(m, 13.0, -1.0) == 2)
        self.assertIsNotNone(g, "no medium at (13, 1) and high at (13, -1) from the BEV image")
        self.assertEqual(cell(g, 13.0, 2.5), -1, "beside the image nothing is explored")
        bad = Image()
        bad.header = img.header
        bad.height, bad.width, bad.encoding, bad.step = 1, 1, "rgb8", 3
        bad.data = bytes(3)
        self.visual.publish(bad)
        d = self.diag.wait(lambda a: diag_value(a, "visual skipped malformed") == 1)
        self.assertIsNotNone(d, "a non-32FC3 image is not counted as malformed")
        self.assertEqual(diag_value(d, "visual used"), 1)
        # An image of another size than its geometry's is malformed; a broken geometry is
        # refused and the last good one kept.
        small = Image(height=20, width=80, encoding="32FC3", is_bigendian=0, step=80 * 12, data=probs[:20].tobytes())
        small.header = img.header
        self.visual.publish(small)
        self.assertIsNotNone(self.diag.wait(lambda a: diag_value(a, "visual skipped malformed") == 2))
        self.geometry.publish(MapMetaData(resolution=0.0, width=80, height=40))
        self.assertIsNotNone(self.diag.wait(lambda a: diag_value(a, "visual geometry refused") == 1))
        img.header.stamp = rospy.Time.now()
        self.visual.publish(img)
        self.assertIsNotNone(self.diag.wait(lambda a: diag_value(a, "visual used") == 2))

    def test_2_estimate_without_transform_is_skipped_and_counted(self):
        before = self.diag.wait(lambda a: diag_value(a, "proprio received") is not None)
        skipped = diag_value(before, "proprio skipped no transform")
        self.proprio.publish(estimate("nowhere", 0.0, 0.0, 0.17, [0.8, 0.1, 0.1]))
        d = self.diag.wait(lambda a: diag_value(a, "proprio skipped no transform") == skipped + 1)
        self.assertIsNotNone(d, "the skip is not counted on /diagnostics")
        self.assertEqual([s.level for s in d.status if s.name == "/map: inputs"], [2**0])  # WARN

    def test_3_save_writes_files_octomap_reads(self):
        self.assertIsNotNone(self.grid.wait(lambda m: cell(m, 2.0, 0.0) == 0))
        res = rospy.ServiceProxy("/map/save_map", Trigger)()
        self.assertTrue(res.success, res.message)
        for suffix in (".ot", ".bt", "_grid/mobility_class.png", "_grid/mobility.yaml", "_grid/mobility_probs.npy"):
            self.assertTrue(os.path.isfile(self.map_path + suffix), self.map_path + suffix)
        with open(self.map_path + ".bt", "rb") as f:
            head = f.read(200)
        self.assertTrue(head.startswith(b"# Octomap OcTree binary file"))
        self.assertIn(b"\nid OcTree\n", head)
        with open(self.map_path + ".ot", "rb") as f:
            self.assertIn(b"\nid MobilityOcTree\n", f.read(300))
        # OctoMap's own tool opens the occupancy file.
        out = self.map_path + "_check.bt"
        r = subprocess.run(["convert_octree", self.map_path + ".bt", out], capture_output=True, text=True, timeout=60)
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertTrue(os.path.getsize(out) > 100)

    def test_4_corrupt_map_is_refused_at_start(self):
        with open(self.map_path + ".ot", "rb") as f:
            data = f.read()
        bad = self.map_path + "_corrupt.ot"
        with open(bad, "wb") as f:
            f.write(data[: len(data) // 2])
        r = subprocess.run(
            ["rosrun", "ssma_map", "map_node", "__ns:=/corrupt", "__name:=map", "_load_path:=" + bad],
            capture_output=True,
            text=True,
            timeout=60,
        )
        self.assertEqual(r.returncode, 1, r.stdout + r.stderr)
        self.assertIn("refusing map file", r.stdout + r.stderr)
        self.assertIn("truncated", r.stdout + r.stderr)
        # The saved file itself loads.
        p = subprocess.Popen(
            ["rosrun", "ssma_map", "map_node", "__ns:=/reload", "__name:=map", "_load_path:=" + self.map_path + ".ot"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            rospy.wait_for_service("/reload/map/save_map", timeout=30.0)
        finally:
            p.terminate()
            p.wait(timeout=30)

    def test_5_clear_empties_the_grid(self):
        res = rospy.ServiceProxy("/map/clear_map", Trigger)()
        self.assertTrue(res.success)
        g = self.grid.wait(lambda m: m.info.width == 0 and m.info.height == 0)
        self.assertIsNotNone(g, "no empty grid after ~clear_map")


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "map_node", MapNodeTest, sys.argv)
