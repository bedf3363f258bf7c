#!/usr/bin/env python3
"""rostest: sim_node's strict lockstep. The clock waits at 0 for the driver's ready message;
a command stamped t acts at t + PERIOD, and the sim holds there until it has it, however slow
the driver; when the driver's publisher goes away it runs on and the watchdog brakes."""

import sys
import threading
import time
import unittest

import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

from ssma_msgs.msg import DriveCommand
from ssma_msgs.srv import ResetVehicle

PERIOD = 0.05  # s, the launch file's lockstep
ODOM_PERIOD = 0.02  # s, config/sensors.yaml's odom_rate


class SimLockstepTest(unittest.TestCase):
    def test_waits_for_each_tick_then_runs_on_when_the_driver_is_gone(self):
        rospy.init_node("sim_lockstep_test")
        lock = threading.Lock()
        diags, clock, odoms = {}, [0.0], []

        def on_diag(m):
            for s in m.status:
                if s.name == "ssma_sim: simulator":
                    with lock:
                        diags.update({kv.key: kv.value for kv in s.values})

        def on_clock(m):
            with lock:
                clock[0] = max(clock[0], m.clock.to_sec())

        def on_odom(m):
            with lock:
                odoms.append(m.header.stamp.to_sec())

        def sim_time():
            with lock:
                return clock[0]

        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=50)
        rospy.Subscriber("/clock", Clock, on_clock, queue_size=100, tcp_nodelay=True)
        rospy.Subscriber("/ground_truth/odom", Odometry, on_odom, queue_size=1000, tcp_nodelay=True)
        pub = rospy.Publisher("/cmd_drive", DriveCommand, queue_size=100)
        deadline = time.monotonic() + 60.0
        while pub.get_num_connections() == 0:
            time.sleep(0.05)
            self.assertLess(time.monotonic(), deadline, "the simulator never subscribed to /cmd_drive")
        # No ready message yet: the clock stays at 0.
        time.sleep(2.0)
        self.assertEqual(sim_time(), 0.0, "the sim started before its driver was ready")
        pub.publish(DriveCommand(mode=DriveCommand.SPEED, speed=0.0))  # ready: stamp 0

        # A slow driver: each tick's command 0.1 s of wall time after the odometry that
        # serves it (2.5 s of sim time at 0.5x real time). Before each command goes out, the
        # sim must still be at or before the instant it acts at; once it is out, the sim must
        # take it as the one it waits for and run on (stamps go through rospy.Time.from_sec,
        # which truncates: 2.15 s is 2.149999999, the tick where a 1 ns slack fell short).
        # At tick 2.20, as driver_node does, the vehicle is reset before that tick's command:
        # the sim answers when the command of 2.15 acts (at 2.20 + PERIOD), not after
        # lockstep_timeout.
        rospy.wait_for_service("/sim/reset_vehicle", timeout=30.0)
        reset = rospy.ServiceProxy("/sim/reset_vehicle", ResetVehicle)
        served, ahead, reset_s = 0, [], None
        next_tick = 1
        while served < 50:
            self.assertLess(time.monotonic(), deadline, f"only {served} ticks served")
            with lock:
                stamps = list(odoms)
            tick = next_tick * PERIOD
            # the odometry that is the newest state at the tick: s <= tick < s + ODOM_PERIOD
            if not any(s <= tick + 1e-9 < s + ODOM_PERIOD for s in stamps):
                time.sleep(0.005)
                continue
            time.sleep(0.1)
            ahead.append(sim_time() - tick)
            if next_tick == 44:
                t0 = time.monotonic()
                answer = reset(random=True, x=0.0, y=0.0, yaw=0.0, stamp=rospy.Time.from_sec(tick))
                reset_s = time.monotonic() - t0
                self.assertTrue(answer.success, answer.message)
            cmd = DriveCommand(mode=DriveCommand.SPEED, speed=1.0)
            cmd.header.stamp = rospy.Time.from_sec(tick)
            pub.publish(cmd)
            taken = time.monotonic() + 5.0
            while sim_time() < tick + PERIOD + 1e-6:
                self.assertLess(
                    time.monotonic(), taken, f"the command of {tick:.2f} s was not taken (sim at {sim_time()})"
                )
                time.sleep(0.002)
            next_tick += 1
            served += 1
        rospy.loginfo("lockstep: the reset at 2.20 s answered in %.2f s of wall time", reset_s)
        self.assertLess(reset_s, 5.0, "the reset waited for a command the driver sends only once answered")
        rospy.loginfo("lockstep: sim time past each tick before its command: max %.3f s", max(ahead))
        self.assertLessEqual(max(ahead), PERIOD + 1e-6, "the sim ran past a command's instant without it")
        self.assertGreaterEqual(max(ahead), PERIOD - 1e-6, "a slow driver should find the sim waiting")

        # The driver goes away: the sim runs on alone, and the watchdog brakes the vehicle.
        pub.unregister()
        t0 = sim_time()
        time.sleep(2.0)
        self.assertGreater(sim_time() - t0, 5.0, "still waiting for a driver that is gone")
        while True:
            with lock:
                state = dict(diags)
            if state.get("driver_losses") == "1" and state.get("watchdog_braking") == "true":
                break
            self.assertLess(time.monotonic(), deadline, f"no driver loss and braking on /diagnostics: {state}")
            time.sleep(0.1)
        self.assertGreaterEqual(int(state["lockstep_waits"]), 40)
        self.assertEqual(state["lockstep_timeouts"], "0")


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "sim_lockstep", SimLockstepTest, sys.argv)
