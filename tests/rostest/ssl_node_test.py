#!/usr/bin/env python3
"""rostest (system): ssl_node trains its head online on a short simulated drive.

The test writes the extractor, starts ssl_node, then the simulator with the random-goal
driver (launch/collect.launch: seed 8, 1x real time, no lockstep, DRIVE s of sim time, no bag; the sim
writes the world's ground truth into a temporary folder). Checks: the training thread runs at
nice +TRAIN_NICE (skipped when the node's nice is above 19 - TRAIN_NICE: the kernel clamps it
at 19); predictions for the camera images in the BEV frame and size; malformed estimates
counted; ~pause stops the steps and ~resume restarts them; autosave; ~save writes a
checkpoint that seg_train.load_segmenter reads; ~load restores one; and the issue's check:
after the drive, the saved head's mean recall over the drive's BEV views (every third),
against the world's ground truth (full masks), beats chance by a clear margin. Scored are the
classes the head got labels for (at least 1 % of the replay buffer's labeled pixels) that
hold at least 5 % of the views' pixels: a class first met at the end of the drive, whose
frames are still waiting for the vehicle to leave them, cannot have been learned yet (it is
logged, with all the figures).

Label source: the /mobility/proprio estimates are published by this test from the
simulator's ground truth (the class under the footprint at the middle of each 1 s window,
at 10 Hz of sim time as proprio_node does: the same message, the same window), NOT by
proprio_node's LSTM: no LSTM can be trained in the test's time (the scenario's, trained on
its own worlds, gives projected labels that agree with the ground truth on ~97 % of the
pixels in ``ssma train-ssl``), and what is tested here is ssl_node: TF pose history,
delay-aware projection, replay, training and publishing. launch/ssl.launch feeds it
proprio_node's.

Extractor: a randomly initialised MobileNetSegmenter saved with seg_train.save_segmenter
(no ``train-cnn`` run fits the time); its frozen random features separate the terrain looks
well enough for the head to learn them. Its head layers are random too, so the node retrains
the whole head (``ssl/retrain: head``), not only the classifier (the default, over a trained
extractor's head).
"""

import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import numpy as np
import rospkg
import rospy
import rostest
import torch
from diagnostic_msgs.msg import DiagnosticArray
from fault_helpers import node_pid
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image
from ssl_helpers import mean_recall, predict, start, thread_nices, wall_wait
from std_srvs.srv import Trigger

from ssma_learning.bev import BevConfig
from ssma_learning.bev_labels import IGNORE, GroundTruthMap, full_mask
from ssma_learning.label_projection import PoseHistory
from ssma_learning.ros.footprint import footprint_class
from ssma_learning.ros.nodes.ssl_training import TRAIN_NICE
from ssma_learning.ros.poses import yaw_of
from ssma_learning.seg_train import confusion, load_segmenter, metrics_of, save_segmenter
from ssma_learning.segmentation import MobileNetSegmenter, SegmentationConfig
from ssma_msgs.msg import MobilityEstimate

# Seed 8 drives over high- and medium-mobility patches in its first minute, as the driver
# drove before strict lockstep: the sim runs here without lockstep (lockstep:=0, commands act
# as they arrive), and this test's drive is not reproducible. In lockstep (commands acting a
# period after their stamp) seed 8 labels only high-mobility ground in 70 s.
SEED, DRIVE, RTF = 8, 70.0, 1.0
BEV = BevConfig()  # 128 x 128 cells of 5 cm: the default grid
NODE = "/ssl"
DIAG = "ssma_learning: ssl_node"
TRAINED_SHARE = 0.01  #: nor classes with less of the labeled pixels in the replay buffer


class SslNodeTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.t0 = time.monotonic()
        rospy.init_node("ssl_node_test")
        torch.set_num_threads(1)
        cls.tmp = pathlib.Path(tempfile.mkdtemp(prefix="ssl_node_test_"))
        cls.extractor = cls.tmp / "extractor.pt"
        torch.manual_seed(0)
        save_segmenter(cls.extractor, MobileNetSegmenter(SegmentationConfig()).eval(), BEV)
        cls.ckpt = cls.tmp / "online.pt"
        cls.node = cls.sim = cls.sim_log = None
        cls.addClassCleanup(cls.cleanup)  # runs even when setUpClass fails half-way
        cls.lock = threading.Lock()
        cls.gt, cls.poses, cls.next_estimate = None, PoseHistory(horizon=600.0), None
        cls.camera_stamps, cls.visual, cls.bevs, cls.diag, cls.last_image = [], {}, {}, [], None
        cls.est_pub = rospy.Publisher("/mobility/proprio", MobilityEstimate, queue_size=50)
        cls.image_pub = rospy.Publisher("/camera/image_raw", Image, queue_size=2)
        rospy.Subscriber("/ground_truth/odom", Odometry, cls.on_odom, queue_size=200)
        rospy.Subscriber("/camera/image_raw", Image, cls.on_camera, queue_size=20, buff_size=2**24)
        rospy.Subscriber("/mobility/visual", Image, cls.on_visual, queue_size=20)
        rospy.Subscriber("/mobility/bev", Image, cls.on_bev, queue_size=20, buff_size=2**24)
        rospy.Subscriber("/diagnostics", DiagnosticArray, cls.on_diag, queue_size=20)
        cls.node = start(
            [
                "rosrun",
                "ssma_learning",
                "ssl_node.py",
                f"__name:={NODE[1:]}",
                f"_extractor:={cls.extractor}",
                f"_checkpoint_path:={cls.ckpt}",
                "_autosave_period:=20.0",
                "_ssl/retrain:=head",  # the random extractor's own head layers hold nothing to keep
            ]
        )
        for srv in ("save", "load", "pause", "resume"):
            rospy.wait_for_service(f"{NODE}/{srv}", timeout=90.0)
        cls.call = {s: rospy.ServiceProxy(f"{NODE}/{s}", Trigger) for s in ("save", "load", "pause", "resume")}
        rospy.loginfo("ssl_node_test: ssl_node up after %.1f s (wall)", time.monotonic() - cls.t0)
        # The drive starts once the node is up: no camera frame is lost to its start-up.
        root = pathlib.Path(rospkg.RosPack().get_path("ssma_tests")).resolve().parent
        cls.run_dir = cls.tmp / "run"
        cls.sim_log = open(cls.tmp / "collect.log", "w")  # noqa: SIM115 (closed in cleanup)
        cls.sim = start(
            [
                "roslaunch",
                str(root / "launch" / "collect.launch"),
                f"seed:={SEED}",
                f"real_time_factor:={RTF}",
                f"duration:={DRIVE}",
                f"out_dir:={cls.run_dir}",
                "record:=false",
                "lockstep:=0.0",
            ],
            stdout=cls.sim_log,
            stderr=subprocess.STDOUT,
        )
        gt_dir = cls.run_dir / "ground_truth"
        # The sim writes each file atomically, terrain.yaml last.
        wall_wait(lambda: (gt_dir / "terrain.yaml").is_file(), 60.0)
        cls.gt = GroundTruthMap.load(gt_dir)

    @classmethod
    def cleanup(cls):
        for proc in (cls.sim, cls.node):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)  # roslaunch shuts its nodes down on SIGINT
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
        if cls.sim_log is not None:
            cls.sim_log.close()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    # ---- recorders and the ground-truth estimate source --------------------------------------

    @classmethod
    def on_odom(cls, msg):
        t, p = msg.header.stamp.to_sec(), msg.pose.pose
        with cls.lock:
            cls.poses.add(t, p.position.x, p.position.y, yaw_of(p.orientation))
            if cls.gt is None or t - (cls.poses.t_first or t) < 1.0:
                return
            if cls.next_estimate is not None and t < cls.next_estimate:
                return
            cls.next_estimate = t + 0.1
            label = footprint_class(cls.gt, cls.poses.at(t - 0.5), 1.30, 0.77)
        if label is not None:
            probs = np.full(3, 0.05)
            probs[label] = 0.9
            cls.publish_estimate(msg.header.stamp, label, probs, t - 1.0, t)

    @classmethod
    def publish_estimate(cls, stamp, label, probs, start, end):
        m = MobilityEstimate(label=label, probabilities=list(probs), window_start=start, window_end=end)
        m.header.stamp, m.header.frame_id = stamp, "odom"
        cls.est_pub.publish(m)

    @classmethod
    def on_camera(cls, msg):
        with cls.lock:
            cls.camera_stamps.append(msg.header.stamp.to_sec())
            cls.last_image = msg

    @classmethod
    def on_visual(cls, msg):
        with cls.lock:
            cls.visual[msg.header.stamp.to_sec()] = msg

    @classmethod
    def on_bev(cls, msg):
        with cls.lock:
            cls.bevs[msg.header.stamp.to_sec()] = msg

    @classmethod
    def on_diag(cls, msg):
        for s in msg.status:
            if s.name == DIAG:
                with cls.lock:
                    cls.diag.append({kv.key: kv.value for kv in s.values})

    def values(self):
        with self.lock:
            return dict(self.diag[-1]) if self.diag else {}

    def wait_diag(self, pred, timeout):
        ok = wall_wait(lambda: bool(self.diag) and pred(self.values()), timeout)
        self.assertTrue(ok, f"diagnostics: {self.values()}")
        return self.values()

    @staticmethod
    def array(msg, dtype=np.uint8, channels=1):
        shape = (msg.height, msg.width, channels) if channels > 1 else (msg.height, msg.width)
        return np.frombuffer(msg.data, dtype).reshape(shape)

    # ---- checks ------------------------------------------------------------------------------

    def test_0_training_thread_runs_at_a_lower_priority(self):
        """ssl_node's training thread runs at nice +TRAIN_NICE relative to the node's process."""
        self.assertTrue(wall_wait(lambda: node_pid(NODE), 10.0), f"no PID for {NODE}")
        pid = node_pid(NODE)
        base = thread_nices(pid)[0]
        if base + TRAIN_NICE > 19:  # the kernel clamps a thread's nice at 19: nothing to tell apart
            self.skipTest(f"ssl_node runs at nice {base}: nice {base} + {TRAIN_NICE} is clamped to 19")
        ok = wall_wait(lambda: base + TRAIN_NICE in thread_nices(pid)[1], 5.0)
        self.assertTrue(ok, f"nice of the node {base}, of its threads {thread_nices(pid)[1]}")

    def test_1_predictions_at_the_camera_rate_in_the_bev_frame(self):
        self.wait_diag(lambda v: int(v.get("published", 0)) >= 20, 60.0)
        t0 = rospy.get_time()
        wall_wait(lambda: rospy.get_time() >= t0 + 10.0, 30.0)
        time.sleep(0.5)  # the last predictions of the window are on their way
        with self.lock:
            cams = [t for t in self.camera_stamps if t0 <= t < t0 + 10.0]
            got = [t for t in cams if t in self.visual]
            msg = self.visual[got[-1]] if got else None
        rospy.loginfo("ssl_node_test: %d of %d camera images in 10 sim-s segmented", len(got), len(cams))
        self.assertGreaterEqual(len(cams), 95, "the camera runs at 10 Hz of sim time")
        self.assertGreaterEqual(len(got), 0.9 * len(cams), f"{len(got)} of {len(cams)} images segmented")
        self.assertEqual((msg.height, msg.width, msg.encoding, msg.header.frame_id), (128, 128, "mono8", "base_link"))
        classes = self.array(msg)
        self.assertTrue(set(np.unique(classes).tolist()) <= {0, 1, 2, 255})
        self.assertTrue(0.3 < (classes != 255).mean() < 1.0)

    def test_2_malformed_estimates_are_counted(self):
        before = self.values()
        now = rospy.Time.now()
        t = now.to_sec()
        self.publish_estimate(now, 1, [float("nan"), 0.5, 0.5], t - 1.0, t)
        self.publish_estimate(now, 7, [0.1, 0.2, 0.7], t - 1.0, t)
        self.publish_estimate(now, 2, [0.1, 0.2, 0.7], t, t - 1.0)  # window ends before it starts
        self.publish_estimate(now, 2, [0.5, 0.5, 0.5], t - 1.0, t)

        def counted(v):
            return all(
                int(v.get(k, 0)) >= int(before.get(k, 0)) + 1
                for k in ("nan_estimate", "bad_label", "bad_window", "bad_probabilities")
            )

        self.wait_diag(counted, 20.0)
        self.assertIsNone(self.node.poll(), "ssl_node died")

    def test_3_pause_stops_steps_and_resume_restarts_them(self):
        self.wait_diag(lambda v: int(v.get("steps", 0)) > 0, 60.0)
        self.assertTrue(self.call["pause"]().success)
        paused = self.wait_diag(lambda v: v.get("paused") == "true", 20.0)
        t0 = rospy.get_time()
        wall_wait(lambda: rospy.get_time() >= t0 + 5.0, 20.0)
        time.sleep(1.5)  # a diagnostics message from after the wait
        later = self.values()
        self.assertEqual(later["steps"], paused["steps"], f"{paused} -> {later}")
        self.assertEqual(later["labeled_frames"], paused["labeled_frames"])
        rospy.loginfo("ssl_node_test: %s labeled frames waited during the pause", later["train_queue"])
        self.assertTrue(self.call["resume"]().success)
        self.wait_diag(lambda v: int(v["steps"]) > int(paused["steps"]), 30.0)

    def test_4_recall_after_the_drive(self):
        self.assertTrue(wall_wait(lambda: self.sim.poll() is not None, DRIVE / RTF + 60.0), "the drive did not end")
        rospy.loginfo("ssl_node_test: the drive ended %.1f s (wall) after the start", time.monotonic() - self.t0)
        time.sleep(2.0)  # the training queue drains
        self.assertGreaterEqual(int(self.values()["autosaves"]), 1, self.values())
        self.assertTrue(self.call["pause"]().success)
        answer = self.call["save"]()
        self.assertTrue(answer.success, answer.message)
        self.assertFalse(list(self.tmp.glob(".*.tmp")), "a temporary file was left behind")
        saved = load_segmenter(self.ckpt)
        self.assertEqual(saved.bev, BEV)
        self.assertTrue(saved.meta["self_supervised"])
        self.assertGreater(saved.meta["steps"], 0)
        shutil.copy(self.ckpt, self.tmp / "saved.pt")
        values = self.values()
        # Every third BEV of the drive, scored against the ground truth under it (full masks).
        with self.lock:
            stamps = sorted(set(self.bevs) & set(self.visual))[::3]
            frames = [(t, self.bevs[t], self.visual[t]) for t in stamps]
        cm_final, cm_online = np.zeros((3, 3), np.int64), np.zeros((3, 3), np.int64)
        t_end = stamps[-1]
        for t, bev_msg, visual_msg in frames:
            pose = self.poses.at(t)
            if pose is None:
                continue
            online = self.array(visual_msg)
            truth = full_mask(self.gt, BEV, pose, online != 255)
            ok = truth != IGNORE
            cm_final += confusion(predict(saved.model, self.array(bev_msg, channels=3))[ok], truth[ok])
            if t > t_end - 20.0:  # the online head's own predictions over the last 20 s
                cm_online += confusion(online[ok], truth[ok])
        # Scored: the classes the head got labels for (a class first met at the end of the drive,
        # whose frames still wait for the vehicle to leave them, cannot have been learned yet).
        buffer = np.array([int(values[f"buffer_pixels_{n}"]) for n in ("low", "medium", "high")])
        trained = [k for k in range(3) if buffer[k] >= TRAINED_SHARE * buffer.sum()]
        final, scored, per_class = mean_recall(cm_final, trained)
        online, _, _ = mean_recall(cm_online, trained)
        rospy.loginfo(
            "ssl_node_test: %d frames scored; final head mean recall %.1f %% over classes %s (%s), online "
            "predictions of the last 20 s %.1f %%; diagnostics %s; metrics (all classes) %s",
            len(frames),
            final,
            scored,
            [round(r, 1) for r in per_class],
            online,
            values,
            metrics_of(cm_final),
        )
        self.assertGreaterEqual(len(scored), 2, f"too few classes: truth {cm_final.sum(1)}, labels {buffer}")
        # Chance: a uniform guess scores 33.3 %, a constant one 100 / len(scored) %.
        self.assertGreater(final, max(100.0 / 3, 100.0 / len(scored)) + 15.0, metrics_of(cm_final))
        self.assertTrue(all(r > 100.0 / 3 for r in per_class), per_class)

    def test_5_load_restores_a_checkpoint(self):
        image = self.last_image
        self.assertIsNotNone(image)
        # The drive has ended: ROS time stands still. Stamps a little after it, within the
        # node's ~max_stamp_lead, tell the test's images apart.
        stamp = [rospy.Time.now()]

        def published_by_the_node():
            stamp[0] += rospy.Duration(0.01)
            msg = Image(
                header=image.header,
                height=image.height,
                width=image.width,
                encoding=image.encoding,
                step=image.step,
                data=image.data,
            )
            msg.header.stamp = stamp[0]
            t = stamp[0].to_sec()
            for _ in range(3):
                self.image_pub.publish(msg)
                if wall_wait(lambda: t in self.visual and t in self.bevs, 5.0):
                    break
            with self.lock:
                return self.array(self.bevs[t], channels=3), self.array(self.visual[t])

        for name in ("extractor.pt", "saved.pt"):  # a fresh random head, then the trained one
            shutil.copy(self.tmp / name, self.ckpt)
            answer = self.call["load"]()
            self.assertTrue(answer.success, answer.message)
            bev, classes = published_by_the_node()
            expected = predict(load_segmenter(self.ckpt).model, bev)
            valid = classes != 255
            agree = (classes[valid] == expected[valid]).mean()
            self.assertGreater(agree, 0.995, f"{name}: {agree:.4f} of the cells as the loaded head")
        self.ckpt.write_bytes(b"not a checkpoint")
        answer = self.call["load"]()
        self.assertFalse(answer.success)
        self.assertIn(str(self.ckpt), answer.message)

    def test_6_bad_parameters_stop_the_node_by_name(self):
        corrupt = self.tmp / "corrupt.pt"
        corrupt.write_bytes(b"\x00" * 64)
        runs = {
            "extractor": ["__name:=bad_ssl1"],
            str(corrupt): ["__name:=bad_ssl2", f"_extractor:={corrupt}"],
            "train_budget": ["__name:=bad_ssl3", f"_extractor:={self.extractor}", "_train_budget:=1.5"],
            "max_pose_gap": ["__name:=bad_ssl4", f"_extractor:={self.extractor}", "_max_pose_gap:=0.01"],
        }
        procs = {
            key: start(
                ["rosrun", "ssma_learning", "ssl_node.py", *args],
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            for key, args in runs.items()
        }
        for key, proc in procs.items():
            out, _ = proc.communicate(timeout=90)
            self.assertEqual(proc.returncode, 2, out)
            self.assertIn(key, out)


if __name__ == "__main__":
    rostest.rosrun("ssma_tests", "ssl_node", SslNodeTest, sys.argv)
