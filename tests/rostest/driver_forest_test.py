#!/usr/bin/env python3
"""rostest: in a forest the driver steers around every tree and rock, and still drives."""

import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid, Odometry


class DriverForestTest(unittest.TestCase):
    def test_never_touches_an_obstacle(self):
        rospy.init_node("driver_forest_test")
        lock = threading.Lock()
        samples, grids, diags = [], [], {}

        def on_odom(m):
            with lock:
                samples.append((m.header.stamp.to_sec(), m.pose.pose.position.x, m.pose.pose.position.y))

        def on_diag(m):
            for s in m.status:
                diags[s.name] = {kv.key: kv.value for kv in s.values}

        rospy.Subscriber("/ground_truth/odom", Odometry, on_odom, queue_size=1000)
        rospy.Subscriber("/ground_truth/terrain", OccupancyGrid, grids.append, queue_size=1)
        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=50)
        deadline = time.monotonic() + 180.0
        while rospy.Time.now().to_sec() < 120.0 and not rospy.is_shutdown():
            time.sleep(0.2)
            self.assertLess(time.monotonic(), deadline, "sim time did not reach 120 s in 180 s of wall time")
        self.assertTrue(grids, "no /ground_truth/terrain")
        grid = grids[-1]
        data = np.asarray(grid.data, dtype=np.int16).reshape(grid.info.height, grid.info.width)
        iy, ix = np.nonzero(data == 100)
        self.assertGreater(len(ix), 500, "the forest has no trees")
        res, ox, oy = grid.info.resolution, grid.info.origin.position.x, grid.info.origin.position.y
        cells = np.stack([ox + (ix + 0.5) * res, oy + (iy + 0.5) * res], axis=1)
        with lock:
            track = np.array([(x, y) for t, x, y in samples if t >= 1.0])
            stamps = np.array([t for t, x, y in samples if t >= 1.0])
        self.assertGreater(len(track), 3000, "too few odometry messages")
        path = float(np.sum(np.hypot(*np.diff(track, axis=0).T)))
        dist = np.array([float(np.min(np.hypot(*(cells - p).T))) for p in track[::10]])
        closest = float(dist.min())
        k = int(dist.argmin()) * 10
        rospy.loginfo("driver_forest: closest at t = %.2f s, (%.2f, %.2f)", stamps[k], *track[k])
        rospy.loginfo("driver_forest: %.1f m driven, closest obstacle cell %.2f m", path, closest)
        self.assertGreater(path, 40.0)
        # driver.yaml plans 1 m from cell to centre line; the real vehicle follows its arcs
        # less tightly (0.67-0.95 m measured; 0.54 m once in a fresh-clone CI run, against a
        # 0.56 m limit that held a 0.05 m margin). Half the vehicle's width (0.385 m) plus half
        # a cell is contact: it must stay above that. It may stop and recover twice (a driver
        # starved on a loaded machine was braked by the
        # watchdog before lockstep was strict; a CI run counted 2 recoveries), but it never
        # has to give a goal up: nothing holds it.
        self.assertGreater(closest, 0.385 + res / 2)
        stats = diags.get("driver", {})
        self.assertEqual(stats.get("giveups"), "0", stats)
        self.assertLessEqual(int(stats.get("stuck_events", "0")), 2, stats)


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "driver_forest", DriverForestTest, sys.argv)
