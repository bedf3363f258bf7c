#!/usr/bin/env python3
"""rostest: planner_node holds a simulator in lockstep while it has no goal (idle_hold), so that a
reset and a goal happen at the same ticks every run (ssma navigate)."""

import math
import re
import time
import unittest

import actionlib
import rospy
import rostest
from actionlib_msgs.msg import GoalStatus
from move_base_msgs.msg import MoveBaseAction
from nav_msgs.msg import Odometry
from planner_helpers import goal
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Time

from ssma_msgs.srv import ResetVehicle

PERIOD = 0.1  # s, navigate.launch's lockstep
SETTLE = 1.0  # s, config/planner.yaml's goal_settle


class PlannerHoldTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("planner_hold_test")
        cls.clock = 0.0
        cls.odom = []
        rospy.Subscriber("/clock", Clock, cls._on_clock, queue_size=10)
        rospy.Subscriber("/ground_truth/odom", Odometry, lambda m: cls.odom.append(m), queue_size=1000)
        cls.held = []  # planner/idle_hold: the ticks held
        rospy.Subscriber("/planner/idle_hold", Time, lambda m: cls.held.append(m.data.to_sec()), queue_size=10)
        cls.client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
        assert cls.client.wait_for_server(rospy.Duration(60.0)), "no move_base action server"
        rospy.wait_for_service("/sim/reset_vehicle", 60.0)
        cls.reset = rospy.ServiceProxy("/sim/reset_vehicle", ResetVehicle)

    @classmethod
    def _on_clock(cls, msg):
        cls.clock = msg.clock.to_sec()

    def held_clock(self, still=1.0, limit=60.0):
        """The clock once it has stood still for ``still`` s of wall time."""
        deadline = time.monotonic() + limit
        last, since = self.clock, time.monotonic()
        while time.monotonic() < deadline:
            time.sleep(0.02)
            if self.clock != last:
                last, since = self.clock, time.monotonic()
            elif last > 0 and time.monotonic() - since >= still:
                return last
        self.fail(f"the clock did not stand still for {still} s within {limit} s (at {self.clock:.2f} s)")

    def held_tick(self, after, limit=60.0):
        """The tick planner/idle_hold names, the first after ``after``."""
        deadline = time.monotonic() + limit
        while time.monotonic() < deadline:
            ticks = [t for t in self.held if t > after + 1e-6]
            if ticks:
                return ticks[0]
            time.sleep(0.02)
        self.fail(f"no held tick after {after:.2f} s within {limit} s")

    def test_hold_reset_goal_hold(self):
        tick = self.held_tick(0.0)
        held = self.held_clock()
        self.assertAlmostEqual(held, tick + PERIOD, delta=1e-6, msg="the sim does not wait at the held tick's command")
        t = time.monotonic()
        r = self.reset(random=False, x=0.0, y=0.0, yaw=0.0, stamp=rospy.Time.from_sec(held - PERIOD))
        self.assertTrue(r.success, r.message)
        self.assertLess(time.monotonic() - t, 5.0, "the reset stamped with the held tick waited")
        self.assertAlmostEqual(self.clock, held, delta=1e-6, msg="the clock moved before a goal came")
        self.client.send_goal(goal(12.0, 0.0))
        self.assertTrue(self.client.wait_for_result(rospy.Duration(120.0)), "no result in 120 s")
        self.assertEqual(self.client.get_state(), GoalStatus.SUCCEEDED, self.client.get_goal_status_text())
        text = self.client.get_goal_status_text()
        ended = re.search(r"\(ended at ([0-9.]+) s\)", text)
        self.assertIsNotNone(ended, text)
        end = float(ended.group(1))
        start = held - PERIOD + SETTLE  # the held tick + goal_settle
        self.assertGreater(end, start + 2.0, text)

        # At rest while settling: no metre driven before the goal's start; then on its way.
        def position(a, b):
            return [
                (m.pose.pose.position.x, m.pose.pose.position.y) for m in self.odom if a <= m.header.stamp.to_sec() <= b
            ]

        settling = position(held, start - 0.05)
        self.assertTrue(settling, "no odometry while settling")
        self.assertLess(max(math.hypot(x, y) for x, y in settling), 0.1, "the vehicle drove while settling")
        self.assertGreater(max(math.hypot(x, y) for x, y in position(start, end)), 8.0)
        # After the goal, held again: at its first idle tick after the end.
        self.assertAlmostEqual(self.held_tick(end), end + PERIOD, delta=1e-6)
        self.assertAlmostEqual(self.held_clock(), end + 2 * PERIOD, delta=1e-6)


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "planner_hold", PlannerHoldTest)
