#!/usr/bin/env python3
"""rostest: proprio_node turns a proprioceptive stream into estimates and Go/No-Go events."""

import os
import subprocess
import sys
import tempfile
import threading
import unittest

import numpy as np
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from ssma_learning.checkpoint import save_checkpoint
from ssma_learning.features import Normalization
from ssma_learning.labeling import Cause, Mobility
from ssma_learning.lstm import build_model
from ssma_learning.presets import preset
from ssma_msgs.msg import GoNoGo, MobilityEstimate, VehicleState

FEATURES = ("ax", "ay", "az", "wx", "wy", "wz", "pitch", "accelerator", "motor_torque")
STUCK_FROM, STUCK_TO, END = 10.0, 20.0, 26.0


def write_checkpoint(path):
    p = preset("default")
    model = build_model(p.model_kind, p.model, len(FEATURES), 3)
    norm = Normalization(np.zeros(len(FEATURES)), np.ones(len(FEATURES)))
    save_checkpoint(
        path, model, p.model_kind, p.model, norm, FEATURES, ("low", "medium", "high"), 100, meta={"rate": 100.0}
    )


class ProprioNodeTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("proprio_node_test")
        cls.tmp = tempfile.mkdtemp()
        cls.checkpoint = os.path.join(cls.tmp, "checkpoint.pt")
        write_checkpoint(cls.checkpoint)
        cls.estimates, cls.events, cls.diag = [], [], []
        rospy.Subscriber("/mobility/proprio", MobilityEstimate, cls.estimates.append, queue_size=1000)
        rospy.Subscriber("/mobility/go_nogo", GoNoGo, cls.events.append, queue_size=100)
        rospy.Subscriber("/diagnostics", DiagnosticArray, cls.diag.append, queue_size=100)
        cls.clock = rospy.Publisher("/clock", Clock, queue_size=10)
        cls.imu = rospy.Publisher("/imu/data", Imu, queue_size=1000)
        cls.state = rospy.Publisher("/vehicle/state", VehicleState, queue_size=1000)
        cls.node = subprocess.Popen(["rosrun", "ssma_learning", "proprio_node.py", f"_checkpoint:={cls.checkpoint}"])
        rospy.rostime.wallsleep(2.0)  # sim time stands still until this test publishes /clock
        cls.feeder = threading.Thread(target=cls.feed, daemon=True)
        cls.feeder.start()
        cls.feeder.join(timeout=200)

    @classmethod
    def tearDownClass(cls):
        cls.node.terminate()
        cls.node.wait(timeout=20)

    @classmethod
    def feed(cls):
        """26 s of sim time at 0.5x real time: driving (vibration, some throttle), then stuck
        with the accelerator floored and the wheels spinning (a traction No-Go), then driving."""
        rng = np.random.default_rng(0)
        dt = 0.01
        for k in range(1, int(END / dt) + 1):
            t = k * dt
            stamp = rospy.Time.from_sec(t)
            cls.clock.publish(Clock(clock=stamp))
            stuck = STUCK_FROM <= t < STUCK_TO
            m = Imu()
            m.header.stamp = stamp
            m.header.frame_id = "imu_link"
            m.orientation.w = 1.0
            m.linear_acceleration.z = 9.81 + (0.03 if stuck else 1.0) * rng.standard_normal()
            m.linear_acceleration.x = float("nan") if k == 300 else 0.0  # one broken sample
            cls.imu.publish(m)
            if k % 2 == 0:
                s = VehicleState()
                s.header.stamp = stamp
                s.accelerator = 1.0 if stuck else 0.4
                s.direction = 1
                s.motor_torque = 5.0 if stuck else 3.0
                s.speed = 0.02 if stuck else 1.5
                s.wheel_rpm = [400.0] * 4 if stuck else [84.0] * 4
                cls.state.publish(s)
            rospy.rostime.wallsleep(dt * 2.0)
        rospy.rostime.wallsleep(1.0)

    def test_estimates_at_10_hz_with_probabilities(self):
        stamps = np.array([e.header.stamp.to_sec() for e in self.estimates])
        in_span = stamps[(stamps > 5.0) & (stamps < 25.0)]
        rate = len(in_span) / 20.0
        self.assertAlmostEqual(rate, 10.0, delta=1.5, msg=f"{rate:.1f} Hz")
        for e in self.estimates[-20:]:
            self.assertAlmostEqual(sum(e.probabilities), 1.0, places=4)
            self.assertEqual(e.label, int(np.argmax(e.probabilities)))
            self.assertAlmostEqual(e.window_end - e.window_start, 0.99, delta=0.02)

    def test_traction_nogo_on_the_stuck_stretch(self):
        nogo = [e for e in self.events if e.cause == Cause.NOGO_TRACTION]
        self.assertTrue(nogo, f"events: {[(e.header.stamp.to_sec(), e.cause) for e in self.events]}")
        first = nogo[0].header.stamp.to_sec()
        self.assertGreaterEqual(first, STUCK_FROM - 1.0)
        self.assertLessEqual(first, STUCK_FROM + 1.5)
        self.assertEqual(nogo[0].mobility, Mobility.LOW)
        self.assertFalse([e for e in self.events if e.cause == Cause.NOGO_TORQUE])
        # Window starts fall on the labeler's 0.5 s hops: the GO window may begin up to a hop early.
        back = [e for e in self.events if e.cause == Cause.GO and e.header.stamp.to_sec() > STUCK_TO - 1.0]
        self.assertTrue(
            back, f"no GO after the stuck stretch: {[(e.header.stamp.to_sec(), e.cause) for e in self.events]}"
        )

    def test_nan_sample_counted_on_diagnostics(self):
        values = {}
        for arr in self.diag:
            for s in arr.status:
                if s.name == "ssma_learning: proprio_node":
                    values = {kv.key: kv.value for kv in s.values}
        self.assertEqual(values.get("dropped_samples"), "1", values)

    def test_missing_checkpoint_stops_the_node(self):
        proc = subprocess.run(
            [
                "rosrun",
                "ssma_learning",
                "proprio_node.py",
                "__name:=bad_proprio",
                "_checkpoint:=/nonexistent/checkpoint.pt",
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        self.assertEqual(proc.returncode, 2, proc.stdout + proc.stderr)
        self.assertIn("/nonexistent/checkpoint.pt", proc.stdout + proc.stderr)


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "proprio_node", ProprioNodeTest, sys.argv)
