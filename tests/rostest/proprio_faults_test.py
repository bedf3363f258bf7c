#!/usr/bin/env python3
"""rostest: proprio_node survives bad input and time going back (issue 16).

The test owns sim time: its feeder publishes /clock, /imu/data (100 Hz), /vehicle/state
(50 Hz) and TF odom -> base_link (20 Hz) on one timeline, at about real time, so every
count below is exact whatever the load. Faults, in order (s of sim time):

- 5.5-6.2: IMU samples stamped 30 s ago, unset (0), 30 s ago, 30 s ahead, 0.3 s before the
  newest; three IMU samples with NaN/inf, two state samples with inf/NaN (instead of the good
  ones of their steps): dropped_stale_stamp 3, dropped_future_stamp 1, dropped_out_of_order 1,
  dropped_nan 5, and the buffer is never reset by them;
- 7-10: the IMU stops (no estimate is repeated meanwhile), then comes back (estimates resume
  after one full window);
- 13-15: /vehicle/state stops (no estimate of a window it left more than 0.5 s without), then
  comes back;
- 17: time jumps back to 2 s, as rosbag play --loop does: time_jumped_back 1, the buffer
  starts afresh, estimates and diagnostics go on (a rospy timer without reset=True dies here);
- 6-9.5 of the second timeline: TF stops: estimates go out without a pose (empty frame_id),
  then with it again.

Every estimate is stamped with one of the good IMU samples' stamps, has finite probabilities
summing to 1, and no stamp is published twice.
"""

import math
import os
import sys
import tempfile
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from fault_helpers import Diagnostics, Recorder, count, start
from geometry_msgs.msg import TransformStamped
from proprio_node_test import write_checkpoint
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from ssma_msgs.msg import MobilityEstimate, VehicleState

DT = 0.01
IMU_OFF = (700, 1000)  #: steps of the first timeline without IMU
STATE_OFF = (1300, 1500)  #: steps without vehicle state
JUMP_AT, JUMP_TO = 1700, 200  #: the clock goes back from 17 s to 2 s
TF_OFF = (600, 950)  #: steps of the second timeline without TF
END = 1200  #: last step of the second timeline
BASE_X = 5.0  #: base_link in odom
DIAG = "ssma_learning: proprio_node"


class ProprioFaultsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("proprio_faults_test")
        cls.tmp = tempfile.TemporaryDirectory()
        checkpoint = os.path.join(cls.tmp.name, "checkpoint.pt")
        write_checkpoint(checkpoint)
        cls.estimates = Recorder("/mobility/proprio", MobilityEstimate, queue_size=1000)
        cls.diag = Diagnostics(DIAG)
        cls.clock = rospy.Publisher("/clock", Clock, queue_size=10)
        cls.imu = rospy.Publisher("/imu/data", Imu, queue_size=1000)
        cls.state = rospy.Publisher("/vehicle/state", VehicleState, queue_size=1000)
        cls.tf = tf2_ros.TransformBroadcaster()
        cls.good_stamps = set()  # stamps of the good IMU samples (rounded)
        cls.marks = {}  # event -> wall time
        cls.node = start(
            ["rosrun", "ssma_learning", "proprio_node.py", "__name:=proprio", f"_checkpoint:={checkpoint}"]
        )
        cls.feeder = threading.Thread(target=cls.feed, daemon=True)
        cls.feeder.start()
        cls.feeder.join(timeout=200.0)

    @classmethod
    def tearDownClass(cls):
        cls.node.terminate()
        cls.node.wait(timeout=20)
        cls.tmp.cleanup()

    # ---- the feed ------------------------------------------------------------------------

    @classmethod
    def imu_msg(cls, t, ax=0.0):
        m = Imu()
        m.header.stamp = rospy.Time.from_sec(max(t, 0.0))
        m.header.frame_id = "imu_link"
        m.orientation.w = 1.0
        m.linear_acceleration.x = ax
        m.linear_acceleration.z = 9.81 + 0.5 * math.sin(37.0 * t)
        return m

    @classmethod
    def state_msg(cls, t, torque=3.0, speed=1.5):
        s = VehicleState(accelerator=0.4, direction=1, motor_torque=torque, speed=speed, wheel_rpm=[84.0] * 4)
        s.header.stamp = rospy.Time.from_sec(t)
        return s

    @classmethod
    def feed(cls):
        # The node subscribes once its clock runs: hold the clock at the start until it has.
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and not (cls.imu.get_num_connections() and cls.state.get_num_connections()):
            cls.clock.publish(Clock(clock=rospy.Time.from_sec(DT)))
            time.sleep(0.05)
        time.sleep(0.5)
        extra = {  # first timeline: samples published besides the good one of the step
            550: -30.0,
            560: None,  # stamp 0
            570: -30.0,
            580: 30.0,
            590: -0.3,
        }
        nan_imu, nan_state = {600: float("nan"), 610: float("inf"), 620: float("nan")}, {602: "torque", 612: "speed"}
        loop, n = 0, 0
        while not rospy.is_shutdown():
            n += 1
            if loop == 0 and n > JUMP_AT:
                time.sleep(0.5)  # what is in flight arrives before the jump
                cls.marks["jump"] = time.monotonic()
                loop, n = 1, JUMP_TO
            if loop == 1 and n > END + 300:
                break
            t = round(n * DT, 6)
            cls.clock.publish(Clock(clock=rospy.Time.from_sec(t)))
            if loop == 1 and n > END:  # the clock runs on for the last diagnostics
                time.sleep(DT)
                continue
            if not (loop == 0 and IMU_OFF[0] <= n < IMU_OFF[1]):
                if loop == 0 and n in nan_imu:
                    cls.imu.publish(cls.imu_msg(t, ax=nan_imu[n]))
                else:
                    cls.imu.publish(cls.imu_msg(t))
                    cls.good_stamps.add((loop, round(t, 4)))
            if loop == 0 and n in extra:
                offset = extra[n]
                cls.imu.publish(cls.imu_msg(-1.0 if offset is None else t + offset))
            if n % 2 == 0 and not (loop == 0 and STATE_OFF[0] <= n < STATE_OFF[1]):
                bad = nan_state.get(n) if loop == 0 else None
                cls.state.publish(
                    cls.state_msg(
                        t, torque=math.inf if bad == "torque" else 3.0, speed=math.nan if bad == "speed" else 1.5
                    )
                )
            if n % 5 == 0 and not (loop == 1 and TF_OFF[0] <= n < TF_OFF[1]):
                tr = TransformStamped()
                tr.header.stamp, tr.header.frame_id, tr.child_frame_id = rospy.Time.from_sec(t), "odom", "base_link"
                tr.transform.translation.x, tr.transform.rotation.w = BASE_X, 1.0
                cls.tf.sendTransform(tr)
            if loop == 0 and n == 1600:  # after the faults, before the jump
                cls.marks["before_jump"] = time.monotonic()
            if loop == 1 and n == TF_OFF[1]:
                cls.marks["tf_back"] = time.monotonic()
            time.sleep(DT)
        time.sleep(1.0)

    # ---- checks --------------------------------------------------------------------------

    def loops(self, wall=False):
        """The estimates of each timeline: (stamp, msg) lists, with ``wall`` (wall, stamp, msg)."""
        jump = self.marks["jump"]
        with self.estimates.lock:
            msgs = [(w, m.header.stamp.to_sec(), m) for w, m in self.estimates.msgs]
        first, second = [e for e in msgs if e[0] < jump], [e for e in msgs if e[0] >= jump]
        return (first, second) if wall else ([e[1:] for e in first], [e[1:] for e in second])

    def test_1_estimates_are_valid_and_stamped_from_good_samples(self):
        first, second = self.loops()
        self.assertGreater(len(first), 80, "too few estimates before the jump")
        self.assertGreater(len(second), 40, "too few estimates after the jump")
        for loop, estimates in enumerate((first, second)):
            stamps = [round(t, 4) for t, _ in estimates]
            self.assertEqual(len(stamps), len(set(stamps)), f"an estimate was published twice (timeline {loop})")
            for t, m in estimates:
                self.assertIn((loop, round(t, 4)), self.good_stamps, f"estimate stamped {t} from no good sample")
                p = np.asarray(m.probabilities)
                self.assertTrue(np.isfinite(p).all() and abs(p.sum() - 1.0) < 1e-4, p)
                self.assertTrue(math.isfinite(m.window_start) and 0.9 < m.window_end - m.window_start < 1.1)

    def before_jump(self):
        """The last diagnostics before the jump (all faults of the first timeline counted)."""
        values = self.diag.all(self.marks["before_jump"], self.marks["jump"])
        self.assertTrue(values, "no diagnostics between 16 s and the jump")
        return values[-1]

    def test_2_bad_samples_are_counted_by_name(self):
        d = self.before_jump()
        expected = {
            "dropped_nan": 5,
            "dropped_stale_stamp": 3,
            "dropped_future_stamp": 1,
            "dropped_out_of_order": 1,
            "dropped_samples": 10,
            "time_jumped_back": 0,
            "buffer_resets": 1,  # the IMU's 3 s gap; no bad sample reset it
        }
        self.assertEqual({k: count(d, k) for k in expected}, expected, d)
        self.assertEqual((count(d, "max_stamp_age"), count(d, "max_stamp_lead")), (5.0, 1.0))
        self.assertIsNone(self.node.poll(), "proprio_node died")

    def test_3_a_topic_that_stops_and_comes_back(self):
        first, _ = self.loops()
        stamps = np.array([t for t, _ in first])
        imu_off, imu_on = IMU_OFF[0] * DT, IMU_OFF[1] * DT
        # Silent IMU: nothing new (no estimate repeated); back: one full window (1 s) later.
        self.assertFalse(((stamps > imu_off) & (stamps < imu_on + 0.98)).any(), stamps[(stamps > imu_off - 0.2)][:20])
        self.assertTrue(
            ((stamps >= imu_on + 0.98) & (stamps < imu_on + 2.5)).any(), "no estimate after the IMU came back"
        )
        state_off, state_on = STATE_OFF[0] * DT, STATE_OFF[1] * DT
        # Silent state: none once its newest sample is older than max_gap (0.5 s) at the window's end.
        late = stamps[(stamps > state_off + 0.5) & (stamps < state_on)]
        self.assertFalse(late.size, f"estimates stamped {late} while the state of {state_off} s was the newest")
        self.assertTrue(((stamps >= state_on) & (stamps < state_on + 1.5)).any(), "no estimate after state came back")
        self.assertGreater(count(self.before_jump(), "estimates_without_state"), 0)

    def test_4_time_jumping_back(self):
        _, second = self.loops()
        stamps = np.array([t for t, _ in second])
        self.assertTrue(((stamps >= JUMP_TO * DT + 0.98) & (stamps <= END * DT)).all())
        d = self.diag.wait_for(lambda v: count(v, "time_jumped_back") == 1, 10.0, since=self.marks["jump"] + 2.0)
        self.assertIsNotNone(d, f"no diagnostics counting the jump after it: {self.diag.latest()}")
        self.assertEqual(count(d, "buffer_resets"), 2)  # the IMU gap, and the jump
        self.assertIsNone(self.node.poll(), "proprio_node died")

    def test_5_missing_transform(self):
        _, second = self.loops(wall=True)
        tf_off, tf_on = TF_OFF[0] * DT, TF_OFF[1] * DT
        # Received before the transform came back, 1.6 s after it stopped (the window's middle
        # more than a window's length after the newest transform).
        without = [m for w, t, m in second if tf_off + 1.6 < t and w < self.marks["tf_back"]]
        self.assertGreater(len(without), 5)
        for m in without:  # no pose: no frame, a zero pose
            self.assertEqual(
                (m.header.frame_id, m.pose.position.x), ("", 0.0), f"estimate at {m.header.stamp.to_sec()}"
            )
        with_pose = [m for _, t, m in second if t < tf_off + 1.4 or t > tf_on + 0.6]
        self.assertGreater(len(with_pose), 10)
        for m in with_pose:
            self.assertEqual(m.header.frame_id, "odom")
            self.assertAlmostEqual(m.pose.position.x, BASE_X, places=6)
        d = self.diag.latest()
        self.assertEqual(count(d, "estimates_without_pose"), len([m for _, _, m in second if not m.header.frame_id]))


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "proprio_faults", ProprioFaultsTest, sys.argv)
