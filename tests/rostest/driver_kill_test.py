#!/usr/bin/env python3
"""rostest: the real driver_node, SIGKILLed while it drives the sim in strict lockstep. The sim
must not wait for it (its publisher is gone), count the loss on /diagnostics, and the 0.5 s
command watchdog must brake the vehicle to a stop."""

import math
import os
import signal
import sys
import threading
import time
import unittest
import xmlrpc.client

import rosgraph
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

WATCHDOG = 0.5  # s of sim time, vehicle.yaml's command_timeout


class DriverKillTest(unittest.TestCase):
    def test_a_killed_driver_leaves_the_vehicle_braked(self):
        rospy.init_node("driver_kill_test")
        lock = threading.Lock()
        diags, clock, odom = {}, [0.0], []  # odom: (stamp, speed)

        def on_diag(m):
            for s in m.status:
                if s.name == "ssma_sim: simulator":
                    with lock:
                        diags.update({kv.key: kv.value for kv in s.values})

        def on_clock(m):
            with lock:
                clock[0] = max(clock[0], m.clock.to_sec())

        def on_odom(m):
            v = m.twist.twist.linear
            with lock:
                odom.append((m.header.stamp.to_sec(), math.hypot(v.x, v.y)))

        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=50)
        rospy.Subscriber("/clock", Clock, on_clock, queue_size=100)
        rospy.Subscriber("/ground_truth/odom", Odometry, on_odom, queue_size=1000)

        def sim_time():
            with lock:
                return clock[0]

        deadline = time.monotonic() + 90.0
        # The driver drives: the vehicle is moving at > 0.5 m/s.
        while True:
            with lock:
                moving = bool(odom) and odom[-1][1] > 0.5 and odom[-1][0] > 3.0
            if moving:
                break
            self.assertLess(time.monotonic(), deadline, "the driver never got the vehicle moving")
            time.sleep(0.05)

        uri = rosgraph.Master("/driver_kill_test").lookupNode("/driver")
        code, _, pid = xmlrpc.client.ServerProxy(uri).getPid("/driver_kill_test")
        self.assertEqual(code, 1)
        os.kill(pid, signal.SIGKILL)
        t_kill = sim_time()
        rospy.loginfo("driver_kill: SIGKILL to the driver (pid %d) at %.2f s of sim time", pid, t_kill)

        # The sim runs on without it (lockstep does not wait for a driver that is gone) ...
        while sim_time() < t_kill + WATCHDOG + 4.0:
            self.assertLess(time.monotonic(), deadline, f"the sim stopped at {sim_time():.2f} s without its driver")
            time.sleep(0.05)
        # ... and the vehicle, braked by the watchdog, is at rest within 3 s of it.
        with lock:
            after = [(t, v) for t, v in odom if t > t_kill + WATCHDOG + 3.0]
            before = [v for t, v in odom if t_kill - 0.5 < t <= t_kill]
        self.assertTrue(before and max(before) > 0.5, "the vehicle was not moving when the driver died")
        self.assertTrue(after, "no odometry after the kill")
        self.assertLess(max(v for _, v in after), 0.05, f"still moving {after[-1][0] - t_kill:.1f} s after the kill")
        while True:
            with lock:
                state = dict(diags)
            if state.get("driver_losses") == "1" and state.get("watchdog_braking") == "true":
                break
            self.assertLess(time.monotonic(), deadline, f"no driver loss and braking on /diagnostics: {state}")
            time.sleep(0.1)
        self.assertEqual(state["lockstep_timeouts"], "0")


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "driver_kill", DriverKillTest, sys.argv)
