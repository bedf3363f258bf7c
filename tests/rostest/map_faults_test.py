#!/usr/bin/env python3
"""rostest: map_node survives bad input, time going back and a SIGKILL (issue 16).

Under the test's own /clock (fault_helpers.SimClock). Bad input: estimates with NaN
probabilities or an inf pose, stamped 30 s ago, unset (0) or 30 s ahead, or in a frame
without a transform; visual images mis-encoded, truncated or 30 s old; ROS time jumping back
60 s as ``rosbag play --loop`` does, and an estimate of the timeline before it; the transform
odom -> base_link stopping for 2 s and coming back. Each is skipped and counted under its own
key on /diagnostics, none of it reaches the grid, and good input afterwards does. Then
SIGKILL by PID: roslaunch respawns the node (respawn="true"), which loads its last autosave
(``resume: true``) and publishes the same grid within RESUME_LIMIT s of wall time.
"""

import math
import pathlib
import shutil
import subprocess
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
import tf2_ros
from fault_helpers import Diagnostics, Recorder, SimClock, count, kill, node_pid, respawned, wall_wait
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import MapMetaData, OccupancyGrid
from sensor_msgs.msg import Image

from ssma_msgs.msg import MobilityEstimate

NODE = "/map"
TIMEOUT = 30.0  #: s of wall time for each expected output
RESUME_LIMIT = 30.0  #: s of wall time from SIGKILL to the respawned node's resumed grid
LOW, MEDIUM, HIGH = [0.8, 0.1, 0.1], [0.1, 0.8, 0.1], [0.05, 0.15, 0.8]
BASE_LINK_AT = (30.0, 0.0)  #: where the test's odom -> base_link puts the vehicle (map = odom)


def cell(grid, x, y):
    """Value of the grid cell containing (x, y); None outside."""
    info = grid.info
    col = int(math.floor((x - info.origin.position.x) / info.resolution))
    row = int(math.floor((y - info.origin.position.y) / info.resolution))
    if not (0 <= col < info.width and 0 <= row < info.height):
        return None
    return grid.data[row * info.width + col]


def transform(parent, child, x, y, stamp):
    t = TransformStamped()
    t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, parent, child
    t.transform.translation.x, t.transform.translation.y = x, y
    t.transform.rotation.w = 1.0
    return t


class MapFaultsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("map_faults_test")
        cls.clock = SimClock(start=100.0)
        cls.grid = Recorder("/mobility/grid", OccupancyGrid, queue_size=20)
        cls.diag = Diagnostics(f"{NODE}: inputs")
        cls.proprio = rospy.Publisher("/mobility/proprio", MobilityEstimate, queue_size=50)
        cls.visual = rospy.Publisher("/mobility/visual_probs", Image, queue_size=10)
        # The BEV's grid, latched (a respawned map_node gets it again): 40 x 80 pixels of
        # 0.05 m from 2 m ahead, centred on the frame's x axis, on its z = 0.
        cls.geometry = rospy.Publisher("/mobility/visual_geometry", MapMetaData, queue_size=1, latch=True)
        geometry = MapMetaData(resolution=0.05, width=80, height=40)
        geometry.origin.position.x, geometry.origin.position.y = 2.0, -2.0
        geometry.origin.orientation.w = 1.0
        cls.geometry.publish(geometry)
        # BEV frames: "bev" shows its images at map y = 20, "bev_far" at y = -30.
        cls.static = tf2_ros.StaticTransformBroadcaster()
        stamp = cls.clock.stamp()
        cls.static.sendTransform(
            [
                transform("map", "odom", 0.0, 0.0, stamp),
                transform("map", "bev", 0.0, 20.0, stamp),
                transform("map", "bev_far", 0.0, -30.0, stamp),
            ]
        )
        cls.tf_on = threading.Event()
        cls.tf_on.set()
        threading.Thread(target=cls.publish_tf, daemon=True).start()
        cls.map_dir = pathlib.Path(rospy.get_param(f"{NODE}/map_path")).parent
        cls.addClassCleanup(shutil.rmtree, cls.map_dir, ignore_errors=True)
        rospy.wait_for_service(f"{NODE}/save_map", timeout=60.0)
        wall_wait(
            lambda: cls.proprio.get_num_connections()
            and cls.visual.get_num_connections()
            and cls.geometry.get_num_connections(),
            20.0,
        )
        if cls.diag.wait_for(lambda v: int(v["visual geometry received"]) >= 1, 30.0) is None:
            raise RuntimeError(f"map_node did not take the BEV geometry; diagnostics {cls.diag.latest()}")

    @classmethod
    def publish_tf(cls):
        """odom -> base_link at 20 Hz of wall time while ``tf_on`` is set."""
        br = tf2_ros.TransformBroadcaster()
        while not rospy.is_shutdown():
            if cls.tf_on.is_set():
                br.sendTransform(transform("odom", "base_link", *BASE_LINK_AT, cls.clock.stamp()))
            time.sleep(0.05)

    def estimate(self, x, probs, frame="map", offset=0.0, stamp=None, y=0.0):
        m = MobilityEstimate(label=int(np.nanargmax(probs)), probabilities=probs)
        m.header.stamp = stamp if stamp is not None else self.clock.stamp(offset)
        m.header.frame_id = frame
        m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, 0.17
        m.pose.orientation.w = 1.0
        self.proprio.publish(m)

    def bev(self, probs, frame="bev", offset=0.0, encoding="32FC3", truncate=False):
        img = Image(height=40, width=80, encoding=encoding, is_bigendian=0, step=80 * 12)
        img.header.stamp, img.header.frame_id = self.clock.stamp(offset), frame
        data = np.tile(np.asarray(probs, np.float32), (40, 80, 1)).tobytes()
        img.data = data[: len(data) // 2] if truncate else data
        self.visual.publish(img)

    def wait_grid(self, pred, what):
        g = self.grid.wait(lambda m: pred(m), TIMEOUT)
        self.assertIsNotNone(g, f"no grid with {what}; diagnostics {self.diag.latest()}")
        return g

    def wait_counts(self, expected):
        def holds(v):
            return all(count(v, k) == n for k, n in expected.items())

        got = self.diag.wait_for(holds, TIMEOUT)
        self.assertIsNotNone(got, f"expected {expected}, diagnostics {self.diag.latest()}")
        return got

    def test_1_bad_input_is_counted_by_name_and_never_mapped(self):
        pid = node_pid(NODE)
        self.estimate(2.0, LOW)
        self.wait_grid(lambda m: cell(m, 2.0, 0.0) == 0, "low at (2, 0)")
        # Each bad estimate at its own place: none of those places may appear in the grid.
        self.estimate(6.0, [float("nan"), 0.5, 0.5])
        m = MobilityEstimate(label=2, probabilities=HIGH)
        m.header.stamp, m.header.frame_id = self.clock.stamp(), "map"
        m.pose.position.x, m.pose.position.y, m.pose.orientation.w = float("inf"), 0.0, 1.0
        self.proprio.publish(m)
        self.estimate(10.0, HIGH, offset=-30.0)
        self.estimate(14.0, HIGH, stamp=rospy.Time(0))
        self.estimate(18.0, HIGH, offset=30.0)
        self.estimate(0.0, HIGH, frame="nowhere")
        self.bev(HIGH, encoding="rgb8")
        self.bev(HIGH, truncate=True)
        self.bev(HIGH, frame="bev_far", offset=-30.0)
        self.bev(HIGH)  # good: high at map x 2-4, y 18-22
        self.estimate(22.0, MEDIUM)  # good
        g = self.wait_grid(lambda m: cell(m, 22.0, 0.0) == 1 and cell(m, 3.0, 20.0) == 2, "the good inputs")
        for x in (6.0, 10.0, 14.0, 18.0):
            self.assertIn(cell(g, x, 0.0), (-1, None), f"a skipped estimate reached the grid at x = {x}")
        self.assertIn(cell(g, 3.0, -30.0), (-1, None), "the stale BEV reached the grid")
        d = self.wait_counts(
            {
                "proprio skipped nan": 2,
                "proprio skipped stale stamp": 2,  # 30 s old, and unset
                "proprio skipped future stamp": 1,
                "proprio skipped no transform": 1,
                "proprio used": 2,
                "visual skipped malformed": 2,
                "visual skipped stale stamp": 1,
                "visual used": 1,
                "skipped nan": 2,
                "skipped stale stamp": 3,
                "skipped future stamp": 1,
                "time jumped back": 0,
            }
        )
        self.assertEqual((count(d, "max stamp age s"), count(d, "max stamp lead s")), (5.0, 1.0))
        self.assertEqual(node_pid(NODE), pid, "map_node was restarted")

    def test_2_time_jumping_back_is_counted_and_mapping_goes_on(self):
        before = self.clock.now()
        self.clock.jump_to(before - 60.0)
        wall_wait(lambda: False, 0.5)
        self.estimate(26.0, HIGH, stamp=rospy.Time.from_sec(before + 0.2))  # the timeline before the jump
        self.estimate(26.0, LOW)
        t0 = time.monotonic()
        self.wait_grid(lambda m: cell(m, 26.0, 0.0) == 0, "low at (26, 0) after the jump")
        self.assertIsNotNone(self.grid.wait(lambda m: cell(m, 26.0, 0.0) == 0, TIMEOUT, since=t0))
        self.wait_counts({"time jumped back": 1, "proprio skipped future stamp": 2, "proprio used": 3})

    def test_3_transform_that_stops_and_comes_back(self):
        before = self.diag.wait_for(lambda v: "proprio skipped no transform" in v, TIMEOUT)
        skipped, used = count(before, "proprio skipped no transform"), count(before, "proprio used")
        self.tf_on.clear()
        wall_wait(lambda: False, 1.0)  # the newest transform is 1 s old: estimates of now cannot be placed
        for _ in range(3):
            self.estimate(0.0, MEDIUM, frame="base_link")
            wall_wait(lambda: False, 0.2)
        self.wait_counts({"proprio skipped no transform": skipped + 3, "proprio used": used})
        self.tf_on.set()
        wall_wait(lambda: False, 0.5)
        self.estimate(0.0, MEDIUM, frame="base_link")
        self.wait_grid(lambda m: cell(m, *BASE_LINK_AT) == 1, "medium under base_link once its transform is back")
        self.wait_counts({"proprio skipped no transform": skipped + 3, "proprio used": used + 1})

    def test_4_respawned_node_resumes_its_last_autosave(self):
        saves = count(self.diag.wait_for(lambda v: "autosaves" in v, TIMEOUT), "autosaves")
        self.estimate(34.0, HIGH)  # a change: the next autosave writes it, then the file holds the map as it is
        before = self.wait_grid(lambda m: cell(m, 34.0, 0.0) == 2 and cell(m, *BASE_LINK_AT) == 1, "high at (34, 0)")
        self.assertIsNotNone(self.diag.wait_for(lambda v: count(v, "autosaves") > saves, TIMEOUT), "no autosave")
        pid, t_kill = kill(NODE)
        new_pid = respawned(NODE, pid, RESUME_LIMIT + 30.0)
        self.assertIsNotNone(new_pid, "map_node was not respawned")

        def same(m):
            return m.info.width == before.info.width and tuple(m.data) == tuple(before.data)

        after = self.grid.wait(same, RESUME_LIMIT + 30.0, since=t_kill)
        seconds = (max(t for t, m in self.grid.msgs if m is after) if after else math.inf) - t_kill
        print(
            f"map_faults: respawned map_node (pid {pid} -> {new_pid}) published its resumed grid {seconds:.1f} s "
            "(wall) after the SIGKILL",
            flush=True,
        )
        rospy.loginfo("map_faults: resumed grid %.1f s after the SIGKILL", seconds)
        self.assertIsNotNone(after, "the respawned map_node did not publish the grid it had before the kill")
        self.assertLessEqual(seconds, RESUME_LIMIT)
        explored = sum(1 for v in after.data if v >= 0)
        self.assertGreater(explored, 50, "the resumed grid is nearly empty")
        d = self.diag.wait_for(lambda v: v.get("resumed from", "").endswith(".ot"), TIMEOUT, since=t_kill)
        self.assertIsNotNone(d, f"the new node does not say it resumed: {self.diag.latest()}")
        self.assertEqual(count(d, "proprio received"), 0)  # a new process: its counts start at 0

    def test_5_a_map_that_cannot_be_resumed_stops_the_node_by_name(self):
        base = self.map_dir / "broken"
        base.with_suffix(".ot").write_bytes(b"# Octomap OcTree file\nid MobilityOcTree\nres 0.1\n")
        r = subprocess.run(
            ["rosrun", "ssma_map", "map_node", "__ns:=/broken", "__name:=map", "_resume:=true", f"_map_path:={base}"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        self.assertEqual(r.returncode, 1, r.stdout + r.stderr)
        self.assertIn(f"refusing map file to resume: {base}.ot", r.stdout + r.stderr)


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "map_faults", MapFaultsTest, sys.argv)
