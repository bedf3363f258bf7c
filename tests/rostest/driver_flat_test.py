#!/usr/bin/env python3
"""rostest: the driver moves the vehicle at least 20 m in 60 s of sim time on flat ground."""

import math
import sys
import unittest

import rospy
import rostest
from nav_msgs.msg import Odometry


class DriverFlatTest(unittest.TestCase):
    def test_drives_at_least_20_m_in_60_sim_seconds(self):
        rospy.init_node("driver_flat_test")
        samples = []
        rospy.Subscriber(
            "/ground_truth/odom",
            Odometry,
            lambda m: samples.append((m.header.stamp.to_sec(), m.pose.pose.position.x, m.pose.pose.position.y)),
            queue_size=1000,
        )
        while rospy.Time.now().to_sec() < 1.0 and not rospy.is_shutdown():
            rospy.sleep(0.1)
        start = rospy.Time.now().to_sec()
        while rospy.Time.now().to_sec() < start + 60.0 and not rospy.is_shutdown():
            rospy.sleep(0.2)
        window = [s for s in samples if start <= s[0] <= start + 60.0]
        self.assertGreater(len(window), 1000, "too few odometry messages")
        path = sum(math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(window, window[1:], strict=False))
        rospy.loginfo("driver_flat: %.1f m in 60 sim-s", path)
        self.assertGreaterEqual(path, 20.0)
        self.assertLess(path, 60.0 * 3.1, "faster than the vehicle's top speed")


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "driver_flat", DriverFlatTest, sys.argv)
