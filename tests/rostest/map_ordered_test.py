#!/usr/bin/env python3
"""rostest: map_node's ordered mode merges its two input streams by stamp and publishes a costmap
per whole second of stamp with exactly the inputs up to it; a clear drops older inputs."""

import math
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from diagnostic_msgs.msg import DiagnosticArray
from map_node_test import Latest, cell, diag_value, transform
from nav_msgs.msg import MapMetaData, OccupancyGrid
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from ssma_msgs.msg import MobilityEstimate

WINDOW = 0.5  # s of an estimate's window


def estimate(stamp, x, probs=(0.8, 0.1, 0.1)):
    m = MobilityEstimate()
    m.header.stamp = rospy.Time.from_sec(stamp)
    m.header.frame_id = "map"
    m.probabilities = list(probs)
    m.label = int(np.argmax(probs))
    m.window_end, m.window_start = stamp % 1000.0, stamp % 1000.0 - WINDOW
    m.pose.position.x = x
    m.pose.orientation.w = 1.0
    return m


def bev(stamp):
    """A 10 x 10 BEV of high mobility at x in [30, 31] of the map (its frame 'bev')."""
    img = Image()
    img.header.stamp = rospy.Time.from_sec(stamp)
    img.header.frame_id = "bev"
    img.height = img.width = 10
    img.encoding, img.is_bigendian, img.step = "32FC3", 0, 10 * 12
    img.data = np.tile(np.float32([0.1, 0.1, 0.8]), (10, 10, 1)).tobytes()
    return img


def explored(grid, x, y):
    """Whether the costmap has a cost at (x, y) (inside its window and not -1)."""
    return cell(grid, x, y) not in (None, -1)


class MapOrderedTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("map_ordered_test")
        cls.cost = Latest("/mobility/costmap", OccupancyGrid)
        cls.diag = Latest("/diagnostics", DiagnosticArray)
        cls.tf = tf2_ros.StaticTransformBroadcaster()
        cls.tf.sendTransform([transform("map", "bev", 30.0, 0.0, 0.0)])
        cls.proprio = rospy.Publisher("/mobility/proprio", MobilityEstimate, queue_size=200)
        cls.visual = rospy.Publisher("/mobility/visual_probs", Image, queue_size=200)
        geometry = MapMetaData(resolution=0.1, width=10, height=10)
        geometry.origin.position.x, geometry.origin.position.y = 0.0, -0.5
        geometry.origin.orientation.w = 1.0
        cls.geometry = rospy.Publisher("/mobility/visual_geometry", MapMetaData, queue_size=1, latch=True)
        cls.geometry.publish(geometry)
        rospy.wait_for_service("/map/clear_map", 30.0)
        cls.clear = rospy.ServiceProxy("/map/clear_map", Trigger)
        for pub in (cls.proprio, cls.visual):
            while pub.get_num_connections() == 0 and not rospy.is_shutdown():
                rospy.sleep(0.05)
        rospy.sleep(0.5)

    def test_stamp_order_boundaries_and_clear(self):
        base = math.floor(rospy.get_time()) - 10.0  # whole seconds, in the past (stale is 60 s here)
        # Estimates up to base + 2.5: at x = 5 up to base + 1, at x = 10 after. No visual input
        # yet: nothing may go out (the visual stream has not passed any stamp).
        for k in range(1, 26):
            self.proprio.publish(estimate(base + 0.1 * k, 5.0 if k <= 10 else 10.0))
        rospy.sleep(1.5)
        self.assertFalse([m for m in self.cost.all if m.header.stamp.to_sec() > base], "a costmap before both streams")
        # The visual stream, late, up to base + 2.45: now base + 1 and base + 2 go out.
        for k in range(0, 25):
            self.visual.publish(bev(base + 0.05 + 0.1 * k))
        got = self.cost.wait(lambda m: m.header.stamp.to_sec() >= base + 2 - 1e-6)
        self.assertIsNotNone(got, "no costmap for base + 2")
        rospy.sleep(0.5)
        stamps = [round(m.header.stamp.to_sec() - base, 6) for m in self.cost.all if m.header.stamp.to_sec() > base]
        self.assertEqual(stamps, [1.0, 2.0], "one costmap per whole second passed by both streams, in order")
        first, second = (m for m in self.cost.all if m.header.stamp.to_sec() > base)
        self.assertTrue(explored(first, 5.0, 0.0), "the estimates up to base + 1 are not in its costmap")
        self.assertFalse(explored(first, 10.0, 0.0), "an estimate after base + 1 is in its costmap")
        self.assertTrue(explored(second, 10.0, 0.0))
        self.assertTrue(explored(second, 30.5, 0.0), "the BEVs are not in")
        # A clear at ROS time now: an estimate whose window began before it, a BEV stamped before
        # it: dropped. After it: in.
        self.assertTrue(self.clear().success)
        now = rospy.get_time()
        self.proprio.publish(estimate(now + 0.2, 20.0))  # its window began 0.3 s before the clear
        self.visual.publish(bev(now - 0.1))
        d = self.diag.wait(lambda a: diag_value(a, "ordered: dropped before a clear") >= 2)
        self.assertIsNotNone(d, "inputs from before the clear are not dropped and counted")
        # After the clear: an estimate and a BEV before the next whole second but one, and a
        # pair after it so that both streams pass it (sent once ROS time is past them).
        boundary = math.ceil(now) + 1.0
        while rospy.get_time() < boundary + 0.3 and not rospy.is_shutdown():
            rospy.sleep(0.05)
        self.proprio.publish(estimate(boundary - 0.2, 25.0))
        self.visual.publish(bev(boundary - 0.1))
        self.proprio.publish(estimate(boundary + 0.1, 35.0))
        self.visual.publish(bev(boundary + 0.05))
        got = self.cost.wait(lambda m: abs(m.header.stamp.to_sec() - boundary) < 1e-6)
        self.assertIsNotNone(got, "no costmap for the boundary after the clear")
        self.assertTrue(explored(got, 25.0, 0.0), "the estimate after the clear is not in")
        self.assertFalse(explored(got, 35.0, 0.0), "an estimate after the boundary is in its costmap")
        self.assertFalse(explored(got, 20.0, 0.0), "the estimate of the window across the clear is in the map")
        self.assertFalse(explored(got, 5.0, 0.0), "the cleared map came back")


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "map_ordered", MapOrderedTest)
