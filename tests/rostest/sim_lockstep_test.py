#!/usr/bin/env python3
"""rostest: sim_node's lockstep with a slow driver, and its timeout when the driver stops."""

import sys
import time
import unittest

import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray

from ssma_msgs.msg import DriveCommand

LOCKSTEP = 0.1  # s, the launch file's
TIMEOUT = 1.0  # s of wall time, config/sim.yaml's lockstep_timeout


def sim_now():
    return rospy.Time.now().to_sec()


class SimLockstepTest(unittest.TestCase):
    def test_waits_for_the_driver_then_runs_on_without_it(self):
        rospy.init_node("sim_lockstep_test")
        diags = {}

        def on_diag(m):
            for s in m.status:
                if s.name == "ssma_sim: simulator":
                    diags.update({kv.key: kv.value for kv in s.values})

        rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=50)
        pub = rospy.Publisher("/cmd_drive", DriveCommand, queue_size=10)
        deadline = time.monotonic() + 60.0
        while sim_now() < 1.0:
            time.sleep(0.05)
            self.assertLess(time.monotonic(), deadline, "no /clock")
        # Before any command it runs freely (camera off: far faster than real time).
        t0, w0 = sim_now(), time.monotonic()
        time.sleep(1.0)
        free_rate = (sim_now() - t0) / (time.monotonic() - w0)
        self.assertGreater(free_rate, 10.0)
        # A driver at 5 Hz of wall time: the sim never gets more than LOCKSTEP past the
        # newest stamp, so it runs at about LOCKSTEP x 5 = 0.5x real time.
        # The first command reaches a simulator that is still running freely: it may be
        # well past its stamp by then. Lockstep holds from the second one on.
        ahead, stamps = [], []
        for _ in range(15):
            stamp = rospy.Time.now()
            stamps.append(stamp.to_sec())
            cmd = DriveCommand(mode=DriveCommand.SPEED, speed=0.5, direction=1)
            cmd.header.stamp = stamp
            pub.publish(cmd)
            time.sleep(0.2)
            ahead.append(sim_now() - stamp.to_sec())
        span = sim_now() - stamps[1]
        rospy.loginfo(
            "lockstep: %.2f s of sim time in 2.8 s of wall time; ahead %s", span, [round(a, 2) for a in ahead]
        )
        self.assertLess(max(ahead[1:]), LOCKSTEP + 0.02)
        self.assertLess(span, 14 * (LOCKSTEP + 0.02) + 0.5)
        # Commands stop: after TIMEOUT of wall time it runs freely again.
        time.sleep(TIMEOUT + 0.5)
        t1 = sim_now()
        time.sleep(1.0)
        self.assertGreater(sim_now() - t1, 10.0, "still waiting for a driver that stopped")
        while "lockstep_timeouts" not in diags or diags["lockstep_timeouts"] == "0":
            time.sleep(0.1)
            self.assertLess(time.monotonic(), deadline, f"no lockstep timeout on /diagnostics: {diags}")
        self.assertGreater(int(diags["lockstep_waits"]), 10)


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "sim_lockstep", SimLockstepTest, sys.argv)
