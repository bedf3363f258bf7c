#!/usr/bin/env python3
"""rostest: the simulator's topics, rates, camera, watchdog and bad input."""

import math
import os
import subprocess
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid, Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, Imu, NavSatFix
from std_msgs.msg import Float64

from ssma_msgs.msg import DriveCommand, VehicleState
from ssma_msgs.srv import ResetVehicle

# topic -> (type, expected Hz from config/sensors.yaml and sim.yaml)
RATES = {
    "/clock": (Clock, 100.0),
    "/imu/data": (Imu, 100.0),
    "/vehicle/state": (VehicleState, 50.0),
    "/ground_truth/odom": (Odometry, 50.0),
    "/gps/fix": (NavSatFix, 5.0),
    "/camera/image_raw": (Image, 10.0),
    "/camera/camera_info": (CameraInfo, 10.0),
}


def sim_now():
    return rospy.Time.now().to_sec()


def wait_sim(seconds):
    end = sim_now() + seconds
    while sim_now() < end and not rospy.is_shutdown():
        rospy.sleep(0.05)


class Recorder:
    """Keeps the stamps of every message of a topic (and the last message)."""

    def __init__(self, topic, msg_type):
        self.lock = threading.Lock()
        self.stamps = []
        self.last = None
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=2000, tcp_nodelay=True)

    def _cb(self, msg):
        stamp = msg.clock if hasattr(msg, "clock") else msg.header.stamp
        with self.lock:
            self.stamps.append(stamp.to_sec())
            self.last = msg

    def rate_between(self, t0, t1):
        with self.lock:
            n = sum(1 for s in self.stamps if t0 < s <= t1)
        return n / (t1 - t0)


class Driver:
    """Sends a DriveCommand at 20 Hz of sim time until stopped."""

    def __init__(self):
        self.pub = rospy.Publisher("/cmd_drive", DriveCommand, queue_size=10)
        self.cmd = None
        self.timer = rospy.Timer(rospy.Duration(0.05), self._tick)

    def _tick(self, _):
        if self.cmd is not None:
            self.cmd.header.stamp = rospy.Time.now()
            self.pub.publish(self.cmd)

    def speed(self, v, steer=0.0):
        c = DriveCommand()
        c.mode = DriveCommand.SPEED
        c.speed = v
        c.steering_angle = steer
        self.cmd = c

    def stop_sending(self):
        self.cmd = None


def image_array(msg):
    return np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.width, 3).astype(np.float32)


class SimTopicsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("sim_topics_test")
        cls.rec = {t: Recorder(t, ty) for t, (ty, _) in RATES.items()}
        cls.diag = Recorder("/diagnostics", DiagnosticArray)
        cls.driver = Driver()
        deadline = rospy.get_time() + 60.0
        while sim_now() < 1.0 and not rospy.is_shutdown():
            rospy.sleep(0.1)
            assert rospy.get_time() < deadline or sim_now() > 0, "no /clock from the simulator"

    def test_1_rates_and_sim_time(self):
        t0 = sim_now() + 0.5
        wait_sim(6.5)
        t1 = sim_now() - 0.5
        self.assertGreater(t1 - t0, 4.0, "sim time does not advance")
        for topic, (_, hz) in RATES.items():
            rate = self.rec[topic].rate_between(t0, t1)
            self.assertAlmostEqual(rate, hz, delta=0.15 * hz, msg=f"{topic}: {rate:.1f} Hz, expected {hz} Hz")
        imu = self.rec["/imu/data"].last
        self.assertEqual(imu.header.frame_id, "imu_link")
        self.assertTrue(7.0 < imu.linear_acceleration.z < 12.5, imu.linear_acceleration)
        info = self.rec["/camera/camera_info"].last
        self.assertEqual(info.header.frame_id, "camera_optical_frame")
        self.assertGreaterEqual(info.width, 320)
        self.assertGreaterEqual(info.height, 240)
        self.assertAlmostEqual(info.K[2], info.width / 2.0)
        odom = self.rec["/ground_truth/odom"].last
        self.assertEqual((odom.header.frame_id, odom.child_frame_id), ("odom", "base_link"))

    def test_2_ground_truth_latched(self):
        msg = rospy.wait_for_message("/ground_truth/terrain", OccupancyGrid, timeout=10.0)
        values = set(np.unique(np.array(msg.data, dtype=np.int16)).tolist())
        self.assertTrue({0, 1, 2, 100}.issubset(values), values)
        self.assertGreaterEqual(msg.info.width * msg.info.resolution, 100.0)
        self.assertEqual(msg.header.frame_id, "map")

    def test_3_camera_changes_as_the_vehicle_moves(self):
        self.driver.speed(0.0)
        wait_sim(1.0)
        still_a = image_array(self.rec["/camera/image_raw"].last)
        wait_sim(0.3)
        still_b = image_array(self.rec["/camera/image_raw"].last)
        p0 = self.rec["/ground_truth/odom"].last.pose.pose.position
        self.driver.speed(1.5, 0.25)
        wait_sim(6.0)
        moved = image_array(self.rec["/camera/image_raw"].last)
        p1 = self.rec["/ground_truth/odom"].last.pose.pose.position
        self.assertGreater(math.hypot(p1.x - p0.x, p1.y - p0.y), 4.0, "the vehicle did not move")
        still_diff = float(np.mean(np.abs(still_a - still_b)))
        moved_diff = float(np.mean(np.abs(moved - still_a)))
        self.assertLess(still_diff, 2.0)
        self.assertGreater(moved_diff, 8.0)
        self.assertGreater(float(moved.std()), 10.0, "a flat image is no camera view")

    def test_4_watchdog_stops_the_vehicle(self):
        # Circling at full lock (1.7 m radius) keeps it on the flat high-mobility ground
        # around the spawn point: 10 m straight ahead may be mud that traps it.
        self.driver.speed(2.0, 0.5)
        wait_sim(5.0)
        self.assertGreater(abs(self.rec["/vehicle/state"].last.speed), 1.0)
        self.driver.stop_sending()
        wait_sim(3.0)
        state = self.rec["/vehicle/state"].last
        self.assertLess(abs(state.speed), 0.05)
        self.assertGreater(state.brake, 0.99)
        self.assertEqual(state.accelerator, 0.0)

    def test_5_invalid_command_is_dropped_and_counted(self):
        pub = rospy.Publisher("/cmd_drive", DriveCommand, queue_size=10)
        rospy.sleep(0.5)
        bad = DriveCommand(mode=DriveCommand.SPEED, speed=float("nan"))
        for _ in range(5):
            pub.publish(bad)
            rospy.sleep(0.05)
        wait_sim(2.5)
        values = {}
        msg = self.diag.last
        for status in msg.status:
            if status.name == "ssma_sim: simulator":
                values = {kv.key: kv.value for kv in status.values}
        self.assertGreaterEqual(int(values.get("rejected_commands", "0")), 5, values)
        self.assertTrue(math.isfinite(self.rec["/ground_truth/odom"].last.pose.pose.position.x))
        t = sim_now()
        wait_sim(0.5)
        self.assertGreater(sim_now(), t, "the simulator stopped after a NaN command")

    def test_6_reset_service(self):
        rospy.wait_for_service("/sim/reset_vehicle", timeout=10.0)
        reset = rospy.ServiceProxy("/sim/reset_vehicle", ResetVehicle)
        res = reset(random=False, x=0.0, y=0.0, yaw=1.0)
        self.assertTrue(res.success, res.message)
        self.assertAlmostEqual(res.yaw, 1.0, places=2)
        self.assertFalse(reset(random=False, x=1e4, y=0.0, yaw=0.0).success)
        res = reset(random=True, x=0.0, y=0.0, yaw=0.0)
        self.assertTrue(res.success, res.message)

    def test_7_malformed_parameter_stops_the_node_naming_the_key(self):
        params = rospy.get_param("/sim")
        params["vehicle"]["mass"] = "heavy"
        params["sensors"]["camera"]["enabled"] = False
        rospy.set_param("/bad_sim", params)
        env = dict(os.environ)
        proc = subprocess.run(
            ["rosrun", "ssma_sim", "sim_node", "__name:=bad_sim", "/clock:=/bad_clock"],
            capture_output=True,
            text=True,
            timeout=60,
            env=env,
        )
        self.assertEqual(proc.returncode, 2, proc.stdout + proc.stderr)
        self.assertIn("vehicle/mass", proc.stdout + proc.stderr)

    def test_8_real_time_factor_set_at_run_time(self):
        """~set_real_time_factor paces the sim from then on (snapshot_node releases a throttle
        with it); a negative factor is refused, counted, and the pace stays."""
        pub = rospy.Publisher("/sim/set_real_time_factor", Float64, queue_size=1, latch=True)

        def pace(wall=4.0):
            rospy.rostime.wallsleep(0.5)  # the new factor is in force
            s0, w0 = sim_now(), time.monotonic()
            rospy.rostime.wallsleep(wall)
            return (sim_now() - s0) / (time.monotonic() - w0)

        try:
            pub.publish(Float64(0.5))
            self.assertAlmostEqual(pace(), 0.5, delta=0.1)  # from the launch's 2.0
            pub.publish(Float64(-1.0))
            self.assertAlmostEqual(pace(), 0.5, delta=0.1)
            values = {}
            for status in self.diag.last.status:
                if status.name == "ssma_sim: simulator":
                    values = {kv.key: kv.value for kv in status.values}
            self.assertEqual(values.get("refused_real_time_factors"), "1", values)
            self.assertAlmostEqual(float(values.get("real_time_factor_set", "nan")), 0.5)
        finally:
            pub.publish(Float64(2.0))


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "sim_topics", SimTopicsTest, sys.argv)
