#!/usr/bin/env python3
"""rostest: planner_node drives the simulated vehicle to a goal 30 m away on flat ground
(move_base action), and refuses bad goals with a reason while the vehicle stays still."""

import math
import subprocess
import sys
import unittest

import actionlib
import rospy
import rostest
from actionlib_msgs.msg import GoalStatus
from move_base_msgs.msg import MoveBaseAction
from nav_msgs.msg import Odometry, Path
from planner_helpers import goal


class PlannerFlatTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("planner_flat_test")
        # A second planner with a malformed parameter: it must stop at start-up, naming the key.
        cls.bad = subprocess.Popen(
            ["rosrun", "ssma_planner", "planner_node", "__name:=planner_bad", "_teb/max_speed:=fast"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        cls.odom = []
        cls.plans = []
        rospy.Subscriber("/ground_truth/odom", Odometry, lambda m: cls.odom.append(m), queue_size=1000)
        rospy.Subscriber("/planner/global_plan", Path, lambda m: cls.plans.append(m), queue_size=10)
        cls.client = actionlib.SimpleActionClient("move_base", MoveBaseAction)
        assert cls.client.wait_for_server(rospy.Duration(60.0)), "no move_base action server"

    def position(self):
        p = self.odom[-1].pose.pose.position
        return p.x, p.y

    def refused(self, g, reason):
        self.client.send_goal(g)
        self.assertTrue(self.client.wait_for_result(rospy.Duration(30.0)))
        self.assertEqual(self.client.get_state(), GoalStatus.ABORTED)
        text = self.client.get_goal_status_text()
        self.assertIn(reason, text)
        return text

    def test_1_bad_goals_refused_vehicle_still(self):
        while not self.odom and not rospy.is_shutdown():
            rospy.sleep(0.1)
        x0, y0 = self.position()
        self.refused(goal(500.0, 0.0), "outside the map")
        self.refused(goal(float("nan"), 0.0), "not a finite")
        self.refused(goal(10.0, 0.0, frame="no_such_frame"), "no transform")
        rospy.sleep(2.0)
        x1, y1 = self.position()
        self.assertLess(math.hypot(x1 - x0, y1 - y0), 0.2, "the vehicle moved on a refused goal")

    def test_2_reaches_a_goal_30_m_away(self):
        x0, y0 = self.position()
        gx, gy = x0 + 30.0 * math.cos(0.3), y0 + 30.0 * math.sin(0.3)
        t0 = rospy.Time.now().to_sec()
        self.client.send_goal(goal(gx, gy))
        self.assertTrue(self.client.wait_for_result(rospy.Duration(200.0)), "no result in 200 s")
        self.assertEqual(self.client.get_state(), GoalStatus.SUCCEEDED, self.client.get_goal_status_text())
        took = rospy.Time.now().to_sec() - t0
        # The result can arrive before this node has the odometry of the tick that reached the
        # goal: let it catch up (and the vehicle brake) before looking.
        rospy.sleep(3.0)
        x1, y1 = self.position()
        closest = min(
            math.hypot(gx - m.pose.pose.position.x, gy - m.pose.pose.position.y)
            for m in list(self.odom)
            if m.header.stamp.to_sec() >= t0
        )
        rospy.loginfo(
            "planner_flat: came within %.2f m of the goal, at rest %.2f m from it, in %.1f sim-s",
            closest,
            math.hypot(gx - x1, gy - y1),
            took,
        )
        # Success is declared within the planner's goal_tolerance (1.5 m) at a control tick; the
        # vehicle then brakes from cruise speed and may roll on by up to a metre.
        self.assertLess(closest, 1.6)
        self.assertLess(math.hypot(gx - x1, gy - y1), 3.0)
        self.assertLess(took, 60.0, "30 m at 1.5 m/s should take about 20 s")
        self.assertTrue(self.plans, "no global plan published")
        # It holds there.
        rospy.sleep(2.0)
        x2, y2 = self.position()
        self.assertLess(math.hypot(x2 - x1, y2 - y1), 0.2)

    def test_3_bad_parameter_stops_the_node(self):
        try:
            out, _ = self.bad.communicate(timeout=60.0)
        except subprocess.TimeoutExpired:
            self.bad.kill()
            self.fail("planner_node ran on with a malformed parameter")
        self.assertEqual(self.bad.returncode, 2, out)
        self.assertIn("/planner_bad/teb/max_speed", out)


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "planner_flat", PlannerFlatTest, sys.argv)
