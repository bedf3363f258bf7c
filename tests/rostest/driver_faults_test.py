#!/usr/bin/env python3
"""rostest: the data-collection driver survives bad odometry, time going back and a missing
terrain grid, and keeps the lockstep protocol (issue 16).

The test is the simulator: in lockstep, as sim_node, it publishes /clock and
ground_truth/odom every 0.02 s of sim time and, for each control tick an odometry sample
serves (ssma_sim.driver.ControlTicks), waits for the command stamped with that tick before it
steps a kinematic vehicle by the command. Faults (s of sim time): odometry with a NaN pose
over 5.0-5.5 s and an inf twist at 6 s (26 samples): their ticks get a hold command, every
other one the driver's; no terrain grid at the start (the driver drives without obstacle
avoidance, "missing"), a malformed grid at 8 s (ignored), a good one at 9 s (taken); at 12 s
time goes back to 1 s, as rosbag play --loop does (the driver starts over). Every tick of
both timelines is served exactly once, with finite commands.
"""

import math
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
from fault_helpers import Diagnostics, count, wall_wait
from nav_msgs.msg import OccupancyGrid, Odometry
from rosgraph_msgs.msg import Clock

from ssma_msgs.msg import DriveCommand
from ssma_sim.driver import ControlTicks

PERIOD, ODOM = 0.05, 0.02  #: the driver's control period (config/driver.yaml rate 20 Hz), odometry's
NAN_POSE = (250, 275)  #: odometry steps (of 0.02 s) with a NaN pose
INF_TWIST = 300
BAD_GRID, GOOD_GRID = 400, 450
JUMP_AT, JUMP_TO, END = 600, 50, 200  #: steps: the clock goes back from 12 s to 1 s; ends at 4 s
OBSTACLES = 12  #: obstacle cells of the good grid (far from the vehicle)
WHEELBASE = 0.9
TIMEOUT = 20.0  #: s of wall time for one command


class DriverFaultsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("driver_faults_test")
        cls.lock = threading.Condition()
        cls.commands = []  # (timeline, msg)
        cls.timeline = 0
        cls.diag = Diagnostics("driver")
        rospy.Subscriber("/cmd_drive", DriveCommand, cls.on_command, queue_size=1000, tcp_nodelay=True)
        cls.clock = rospy.Publisher("/clock", Clock, queue_size=10)
        cls.odom = rospy.Publisher("/ground_truth/odom", Odometry, queue_size=100, tcp_nodelay=True)
        cls.terrain = rospy.Publisher("/ground_truth/terrain", OccupancyGrid, queue_size=1, latch=True)
        cls.marks = {}
        cls.held = set()  # (timeline, tick) served by odometry that was not finite
        cls.missing = []  # (timeline, tick) whose command never came
        cls.simulate()

    @classmethod
    def on_command(cls, msg):
        with cls.lock:
            cls.commands.append((cls.timeline, msg))
            cls.lock.notify_all()

    @classmethod
    def wait_command(cls, timeline, tick):
        stamp = rospy.Time.from_sec(tick)
        end = time.monotonic() + TIMEOUT
        with cls.lock:
            while time.monotonic() < end:
                for tl, m in reversed(cls.commands):
                    if tl == timeline and m.header.stamp == stamp:
                        return m
                cls.lock.wait(0.05)
        cls.missing.append((timeline, tick))
        return None

    @staticmethod
    def grid(cells, width=20, height=20):
        g = OccupancyGrid()
        g.info.resolution, g.info.width, g.info.height = 0.5, width, height
        g.info.origin.position.x, g.info.origin.position.y = -45.0, -45.0  # a far corner of the world
        g.info.origin.orientation.w = 1.0
        data = np.zeros(width * height, np.int8)
        data[:OBSTACLES] = 100
        g.data = data.tolist()[:cells]
        return g

    @classmethod
    def simulate(cls):
        cls.clock.publish(Clock(clock=rospy.Time.from_sec(ODOM)))
        ready = wall_wait(lambda: any(m.header.stamp.is_zero() for _, m in cls.commands), 90.0)
        assert ready, "no ready message from the driver"
        x = y = yaw = v = 0.0
        steer = 0.0
        ticks = ControlTicks(PERIOD, ODOM)
        n, timeline = 0, 0
        while True:
            n += 1
            if timeline == 0 and n > JUMP_AT:
                cls.marks["jump"] = time.monotonic()
                with cls.lock:
                    cls.timeline = timeline = 1
                n, ticks = JUMP_TO, ControlTicks(PERIOD, ODOM)
            if timeline == 1 and n > END:
                break
            t = round(n * ODOM, 6)
            cls.clock.publish(Clock(clock=rospy.Time.from_sec(t)))
            if timeline == 0 and n == BAD_GRID:
                cls.terrain.publish(cls.grid(cells=100))  # 100 cells for 20 x 20
            if timeline == 0 and n == GOOD_GRID:
                cls.marks["good_grid"] = time.monotonic()
                cls.terrain.publish(cls.grid(cells=400))
            m = Odometry()
            m.header.stamp, m.header.frame_id, m.child_frame_id = rospy.Time.from_sec(t), "map", "base_link"
            m.pose.pose.position.x, m.pose.pose.position.y = x, y
            m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
            m.twist.twist.linear.x = v
            bad = timeline == 0 and (NAN_POSE[0] <= n < NAN_POSE[1] or n == INF_TWIST)
            if timeline == 0 and NAN_POSE[0] <= n < NAN_POSE[1]:
                m.pose.pose.position.x = float("nan")
            if timeline == 0 and n == INF_TWIST:
                m.twist.twist.linear.x = float("inf")
            cls.odom.publish(m)
            for tick in ticks.due(t):
                if bad:
                    cls.held.add((timeline, round(tick, 6)))
                cmd = cls.wait_command(timeline, tick)
                if cmd is not None and all(map(math.isfinite, (cmd.speed, cmd.steering_angle, cmd.accelerator))):
                    if cmd.mode == DriveCommand.SPEED:
                        v, steer = cmd.speed, cmd.steering_angle
                    else:  # RAW: the accelerator as a share of cruise speed
                        v, steer = 1.5 * cmd.accelerator * cmd.direction, cmd.steering_angle
            x += v * math.cos(yaw) * ODOM
            y += v * math.sin(yaw) * ODOM
            yaw += v * math.tan(steer) / WHEELBASE * ODOM
        cls.clock.publish(Clock(clock=rospy.Time.from_sec(END * ODOM + 1.0)))
        time.sleep(1.0)

    def commands_of(self, timeline):
        return [m for tl, m in self.commands if tl == timeline and not m.header.stamp.is_zero()]

    def test_1_every_tick_served_once_with_finite_commands(self):
        self.assertFalse(self.missing, f"ticks without a command: {self.missing[:10]}")
        spans = {
            0: (1, round(JUMP_AT * ODOM / PERIOD)),
            1: (round(JUMP_TO * ODOM / PERIOD), round(END * ODOM / PERIOD)),
        }
        for timeline, (first, last) in spans.items():
            ks = [round(m.header.stamp.to_sec() / PERIOD) for m in self.commands_of(timeline)]
            self.assertEqual(ks, list(range(first, last + 1)), f"timeline {timeline}: ticks not served once")
            for m in self.commands_of(timeline):
                values = (m.speed, m.steering_angle, m.accelerator, m.brake)
                self.assertTrue(all(map(math.isfinite, values)), m)

    def test_2_non_finite_odometry_gets_a_hold_and_is_counted(self):
        held = [m for m in self.commands_of(0) if (0, round(m.header.stamp.to_sec(), 6)) in self.held]
        self.assertEqual(len(held), 11)  # ticks 5.00-5.45 and 6.00
        for m in held:
            self.assertEqual((m.mode, m.speed, m.steering_angle, m.accelerator), (DriveCommand.SPEED, 0.0, 0.0, 0.0))
        after = [m.speed for m in self.commands_of(0) if 6.1 <= m.header.stamp.to_sec() < 8.0]
        self.assertGreater(max(after), 0.5, "the driver did not drive on after the bad odometry")
        before = [m.speed for m in self.commands_of(0) if 3.0 <= m.header.stamp.to_sec() < 5.0]
        self.assertGreater(np.mean(before), 0.5, "the driver was not driving before the bad odometry")
        d = self.diag.wait_for(lambda v: count(v, "dropped_nan_odometry") == 26, 5.0)
        self.assertIsNotNone(d, self.diag.latest())

    def test_3_missing_and_malformed_terrain_grid(self):
        first = self.diag.all(-1.0, self.marks["good_grid"])
        self.assertTrue(first, "no diagnostics before the grid")
        self.assertEqual(first[0]["obstacle_grid"], "missing")
        d = self.diag.wait_for(lambda v: v["obstacle_grid"] == str(OBSTACLES), 5.0, since=self.marks["good_grid"])
        self.assertIsNotNone(d, f"the grid that came later was not taken: {self.diag.latest()}")
        self.assertEqual(count(d, "dropped_bad_terrain_grid"), 1)

    def test_4_time_jumping_back_starts_the_driver_over(self):
        after = self.commands_of(1)
        self.assertGreater(len(after), 50)
        self.assertTrue(all(JUMP_TO * ODOM <= m.header.stamp.to_sec() <= END * ODOM for m in after))
        self.assertGreater(max(m.speed for m in after), 0.5, "the driver did not drive after the jump")
        d = self.diag.wait_for(lambda v: count(v, "time_jumped_back") == 1, 5.0, since=self.marks["jump"])
        self.assertIsNotNone(d, self.diag.latest())
        self.assertEqual(count(d, "dropped_nan_odometry"), 26)


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "driver_faults", DriverFaultsTest, sys.argv)
