#!/usr/bin/env python3
"""rostest: the sim at 1x until snapshot_node's snapshot is taken, unthrottled after it."""

import sys
import time
import unittest

import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray


class SnapshotReleaseTest(unittest.TestCase):
    def test_the_sim_runs_free_once_the_snapshot_is_taken(self):
        rospy.init_node("snapshot_release_test")
        status = {}

        def on_diag(msg):
            for s in msg.status:
                if s.name == "snapshots":
                    status.update({kv.key: kv.value for kv in s.values}, message=s.message)

        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag)
        deadline = time.monotonic() + 60.0
        while rospy.get_time() < 1.0 and time.monotonic() < deadline:
            time.sleep(0.1)
        self.assertGreater(rospy.get_time(), 0.0, "no /clock from the simulator")
        s0, w0 = rospy.get_time(), time.monotonic()
        time.sleep(3.0)
        before = (rospy.get_time() - s0) / (time.monotonic() - w0)
        self.assertLess(before, 1.3, "the launch's 1x does not hold before the snapshot")
        deadline = time.monotonic() + 150.0
        while status.get("taken") != "1" and time.monotonic() < deadline:
            time.sleep(0.2)
        self.assertEqual(status.get("taken"), "1", status)
        time.sleep(1.0)
        s0, w0 = rospy.get_time(), time.monotonic()
        time.sleep(3.0)
        after = (rospy.get_time() - s0) / (time.monotonic() - w0)
        self.assertGreater(after, 2.0, f"{before:.2f}x before the snapshot, {after:.2f}x after")


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "snapshot_release", SnapshotReleaseTest, sys.argv)
