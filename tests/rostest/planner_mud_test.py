#!/usr/bin/env python3
"""rostest: the mobility-aware planner goes round a mud patch it is shown (a costmap the test
publishes) on its way to a goal 30 m ahead, which the straight line would cross."""

import math
import sys
import threading
import time
import unittest

import rospy
import rostest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry

RES = 0.25
MUD = (10.0, 18.0, -4.0, 4.0)  # x0, x1, y0, y1 (m, map frame)


def costmap():
    """40 m x 40 m around the origin on the planner's lattice: high mobility, the mud square low."""
    g = OccupancyGrid()
    g.header.frame_id = "map"
    g.info.resolution = RES
    n = 161
    g.info.width = g.info.height = n
    g.info.origin.position.x = -5.0 - RES / 2
    g.info.origin.position.y = -20.0 - RES / 2
    g.info.origin.orientation.w = 1.0
    data = []
    for r in range(n):
        y = -20.0 + r * RES
        for c in range(n):
            x = -5.0 + c * RES
            data.append(90 if MUD[0] <= x <= MUD[1] and MUD[2] <= y <= MUD[3] else 5)
    g.data = data
    return g


class PlannerMudTest(unittest.TestCase):
    def test_goes_round_the_mud_it_is_shown(self):
        rospy.init_node("planner_mud_test")
        odom = []
        rospy.Subscriber("/ground_truth/odom", Odometry, lambda m: odom.append(m), queue_size=1000)
        pub = rospy.Publisher("/mobility/costmap", OccupancyGrid, queue_size=1, latch=True)
        goal_pub = rospy.Publisher("/move_base_simple/goal", PoseStamped, queue_size=1, latch=True)
        grid = costmap()
        stop = threading.Event()

        def publish():  # as map_node does, about once a second (wall time)
            while not stop.is_set() and not rospy.is_shutdown():
                grid.header.stamp = rospy.Time.now()
                pub.publish(grid)
                time.sleep(0.5)

        threading.Thread(target=publish, daemon=True).start()
        deadline = time.monotonic() + 60.0
        while not odom and time.monotonic() < deadline:
            time.sleep(0.1)
        self.assertTrue(odom, "no odometry")
        time.sleep(1.0)
        g = PoseStamped()
        g.header.frame_id = "map"
        g.header.stamp = rospy.Time.now()
        g.pose.position.x, g.pose.position.y = 30.0, 0.0
        g.pose.orientation.w = 1.0
        goal_pub.publish(g)
        deadline = time.monotonic() + 150.0
        reached = False
        while time.monotonic() < deadline and not rospy.is_shutdown():
            p = odom[-1].pose.pose.position
            if math.hypot(p.x - 30.0, p.y) < 2.0:
                reached = True
                break
            time.sleep(0.1)
        stop.set()
        self.assertTrue(reached, f"not at the goal: at ({p.x:.1f}, {p.y:.1f})")
        inside = [
            m
            for m in odom
            if MUD[0] + 0.3 < m.pose.pose.position.x < MUD[1] - 0.3
            and MUD[2] + 0.3 < m.pose.pose.position.y < MUD[3] - 0.3
        ]
        ys = [m.pose.pose.position.y for m in odom if MUD[0] <= m.pose.pose.position.x <= MUD[1]]
        rospy.loginfo(
            "planner_mud: %d odometry samples in the mud; |y| >= %.1f m beside it",
            len(inside),
            min(abs(y) for y in ys) if ys else float("nan"),
        )
        self.assertEqual(len(inside), 0, "the vehicle drove into the mud it was shown")
        length = sum(
            math.hypot(b.pose.pose.position.x - a.pose.pose.position.x, b.pose.pose.position.y - a.pose.pose.position.y)
            for a, b in zip(odom, odom[1:], strict=False)
        )
        self.assertLess(length, 1.5 * 30.0, f"a {length:.0f} m detour")


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "planner_mud", PlannerMudTest, sys.argv)
