#!/usr/bin/env python3
"""rostest: planner_node in a forest: refuses a goal in a tree, reaches a goal 25 m away
without touching a tree, and once SIGKILLed mid-drive the simulator's watchdog brakes."""

import math
import sys
import threading
import time
import unittest

import actionlib
import numpy as np
import rospy
import rostest
from actionlib_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray
from fault_helpers import kill
from move_base_msgs.msg import MoveBaseAction
from nav_msgs.msg import OccupancyGrid, Odometry
from planner_helpers import goal

WATCHDOG = 0.5  # s of sim time, vehicle.yaml's command_timeout


class PlannerForestTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("planner_forest_test")
        cls.lock = threading.Lock()
        cls.odom, cls.terrain, cls.diags = [], [], {}
        rospy.Subscriber("/ground_truth/odom", Odometry, cls.on_odom, queue_size=1000)
        rospy.Subscriber("/ground_truth/terrain", OccupancyGrid, lambda m: cls.terrain.append(m), queue_size=1)
        rospy.Subscriber("/diagnostics", DiagnosticArray, cls.on_diag, queue_size=50)
        cls.client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
        assert cls.client.wait_for_server(rospy.Duration(60.0)), "no move_base action server"
        deadline = time.monotonic() + 30
        while (not cls.terrain or not cls.odom) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert cls.terrain and cls.odom, "no ground_truth/terrain or odometry"
        t = cls.terrain[0]
        cls.obstacle = np.array(t.data, dtype=np.int16).reshape(t.info.height, t.info.width) == 100
        cls.res = t.info.resolution
        cls.origin = (t.info.origin.position.x, t.info.origin.position.y)
        ys, xs = np.nonzero(cls.obstacle)
        cls.obstacle_xy = np.stack([cls.origin[0] + (xs + 0.5) * cls.res, cls.origin[1] + (ys + 0.5) * cls.res], axis=1)

    @classmethod
    def on_odom(cls, m):
        with cls.lock:
            cls.odom.append(m)

    @classmethod
    def on_diag(cls, m):
        for s in m.status:
            with cls.lock:
                cls.diags[s.name] = {kv.key: kv.value for kv in s.values}

    def position(self):
        with self.lock:
            p = self.odom[-1].pose.pose.position
        return p.x, p.y

    def clearance(self, x, y):
        return float(np.min(np.hypot(self.obstacle_xy[:, 0] - x, self.obstacle_xy[:, 1] - y))) - self.res / 2

    def free_goal(self, distance):
        """A goal `distance` m from the vehicle with 1.5 m of clearance (the first of 72 bearings)."""
        x0, y0 = self.position()
        for k in range(72):
            a = 2 * math.pi * k / 72
            gx, gy = x0 + distance * math.cos(a), y0 + distance * math.sin(a)
            if abs(gx) < 40 and abs(gy) < 40 and self.clearance(gx, gy) > 1.5:
                return gx, gy
        self.fail("no free goal")

    def test_1_goal_in_a_tree_refused(self):
        x0, y0 = self.position()
        d = np.hypot(self.obstacle_xy[:, 0] - x0, self.obstacle_xy[:, 1] - y0)
        tx, ty = self.obstacle_xy[int(np.argmin(np.where(d > 10, d, np.inf)))]
        self.client.send_goal(goal(float(tx), float(ty)))
        self.assertTrue(self.client.wait_for_result(rospy.Duration(30.0)))
        self.assertEqual(self.client.get_state(), GoalStatus.ABORTED)
        self.assertIn("inside an obstacle", self.client.get_goal_status_text())
        time.sleep(1.0)
        x1, y1 = self.position()
        self.assertLess(math.hypot(x1 - x0, y1 - y0), 0.2)

    def test_2_reaches_a_goal_through_the_forest(self):
        gx, gy = self.free_goal(25.0)
        with self.lock:
            start = len(self.odom)
        self.client.send_goal(goal(gx, gy))
        self.assertTrue(self.client.wait_for_result(rospy.Duration(200.0)), "no result")
        self.assertEqual(self.client.get_state(), GoalStatus.SUCCEEDED, self.client.get_goal_status_text())
        with self.lock:
            driven = [(m.pose.pose.position.x, m.pose.pose.position.y) for m in self.odom[start:]]
        closest = min(self.clearance(x, y) for x, y in driven[::5])
        rospy.loginfo(
            "planner_forest: reached (%.1f, %.1f); base_link came within %.2f m of an obstacle cell", gx, gy, closest
        )
        self.assertGreater(closest, 0.385, "base_link within half the vehicle's width of a tree")

    def test_3_killed_planner_leaves_the_watchdog_to_brake(self):
        gx, gy = self.free_goal(30.0)
        self.client.send_goal(goal(gx, gy))
        deadline = time.monotonic() + 60
        while True:
            with self.lock:
                v = self.odom[-1].twist.twist.linear.x
            if v > 0.5:
                break
            self.assertLess(time.monotonic(), deadline, "the planner never got the vehicle moving")
            time.sleep(0.05)
        kill("/planner")
        with self.lock:
            t_kill = self.odom[-1].header.stamp.to_sec()
        while True:
            with self.lock:
                t = self.odom[-1].header.stamp.to_sec()
            if t > t_kill + WATCHDOG + 4.0:
                break
            self.assertLess(time.monotonic(), deadline + 60, f"the sim stopped at {t:.2f} s without its planner")
            time.sleep(0.05)
        with self.lock:
            after = [m.twist.twist.linear.x for m in self.odom if m.header.stamp.to_sec() > t_kill + WATCHDOG + 3.0]
            sim = dict(self.diags.get("ssma_sim: simulator", {}))
        self.assertTrue(after)
        self.assertLess(max(abs(v) for v in after), 0.05, "still moving after the kill")
        rospy.loginfo(
            "planner_forest: killed at %.1f s, at rest by %.1f s; sim diagnostics %s",
            t_kill,
            t_kill + WATCHDOG + 3.0,
            {k: sim.get(k) for k in ("driver_losses", "watchdog_braking")},
        )


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "planner_forest", PlannerForestTest, sys.argv)
