"""ssl_node: the BEV segmenter's head trained online while driving (the paper's Fig. 16, live).

``ssma train-ssl`` (ssl_command) wired to live topics: a ``VisualNode`` whose segmenter is the
current head of a ``SelfSupervisedTrainer`` over the frozen feature extractor of ``~extractor``
(a ``ssma train-cnn`` checkpoint of other worlds), trained on the proprioceptive estimates that
a ``FrameLabeler`` paints back into earlier BEV frames.

- Poses: TF ``~map_frame`` -> ``~base_frame`` (the simulator's ground truth now, visual odometry
  once it owns odom -> base_link, with no change here), sampled at ``~pose_rate`` Hz of ROS time
  into a ``PoseHistory``, all six degrees of freedom: the labels go where the camera's rays
  meet the footprints (``~projection/camera_rays``, default true; the camera's origin from the
  image's TF, as the BEV projection).
- Inputs: ``camera/image_raw`` + ``camera/camera_info`` (BEV as visual_node) and
  ``mobility/proprio`` (ssma_msgs/MobilityEstimate: header stamp = the window's end, its length
  from window_end - window_start, label, probabilities). Frames and estimates wait, in stamp
  order, until the pose history reaches their stamp (at most ``MAX_WAITING_EVENTS``; older ones
  are dropped as ``frames_without_pose``/``estimates_without_pose``). A frame goes to the labeler
  every ``~spacing`` m driven or ``~turn`` rad turned (``poses.FrameSelector``, as train-ssl). Malformed
  estimates (NaN, probabilities that are not a distribution, a label out of range, a window that
  is negative, longer than ``~max_window`` s or unstamped) are dropped and counted by reason.
- Training: frames the labeler retires queue for a worker thread (at most ``~train_queue``; when
  training falls behind or is paused, the oldest is dropped and counted in ``dropped_behind``). Per frame:
  ``trainer.add`` and its ``ssl/steps_per_frame`` Adam steps, then the thread sleeps so that it
  uses at most ``~train_budget`` of one core (its own CPU time), and a copy of the head becomes
  the model that segments the camera images.
- Outputs, for every camera image, from the current head: ``mobility/bev``, ``mobility/visual``,
  ``mobility/visual_probs`` and ``mobility/visual_geometry`` exactly as visual_node (map_node
  consumes them); ``diagnostics`` at 1 Hz of ROS time.
- Services, std_srvs/Trigger: ``~save`` writes the current segmenter (extractor + head) to
  ``~checkpoint_path`` atomically (load_segmenter and visual_node read it); ``~load`` replaces
  the head by that file's (same extractor and grid, else refused; the optimiser starts afresh);
  ``~pause`` stops training until ``~resume``: head and replay buffer stay as they are, frames
  labeled meanwhile wait in the training queue. ``~autosave_period`` s of ROS time between
  automatic saves (0: off). With ``~resume`` (default true) and an explicit
  ``~checkpoint_path``, a node that starts where that file exists loads its head first (as
  ``~load``; logged, and ``resumed_from``/``resumed_steps`` on /diagnostics): a node respawned
  after a crash goes on from its last save. A file that does not fit (another extractor or
  grid, a broken file) stops the node with the reason rather than be overwritten by the next
  save: move it, or set ``~resume`` false.
- Faults, counted by name on /diagnostics: images as visual_node (``wrong_encoding``,
  ``bad_layout``, ``stale_stamp``, ``future_stamp``, ...), estimates as above and stamped
  outside ``~max_stamp_age``/``~max_stamp_lead`` of the clock (``estimate_stale_stamp``,
  ``estimate_future_stamp``; ``StampLimits``); ``time_jumped_back`` counts the clock going back,
  after which the frames and estimates waiting for labels are retired and the pose history
  starts afresh.

Parameters: ``~extractor`` (required), the fields of ``SslNodeConfig`` by name, ``~bev/*`` and
``~ground_z`` as visual_node, ``~ssl/*`` (``SslConfig``) and ``~projection/*``
(``ProjectionConfig``). An unknown or mistyped key stops the node with its name.

Its parts: the camera side is ``camera.CameraSegmenter``'s (as visual_node's), the training
side ``ssl_training.HeadTraining``'s, the parameters ``ssl_config``'s; here the labeling.
"""

from __future__ import annotations

import collections
import dataclasses
import heapq
import itertools
import pathlib
import sys
import threading

import numpy as np
import rospkg
import rospy
import tf2_ros
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import Image

from ssma_learning.config import ConfigError
from ssma_learning.label_projection import FrameLabeler, PoseHistory, ProjectionConfig
from ssma_learning.ros.nodes.camera import (
    SKIP_REASONS,
    CameraSegmenter,
    ParamError,
    bev_config_from_params,
    rgb_of,
)
from ssma_learning.ros.nodes.ssl_config import (
    ESTIMATE_REASONS,
    ESTIMATE_STAMP_REASONS,
    SslNodeConfig,
    config_from_params,
    estimate_problem,
)
from ssma_learning.ros.nodes.ssl_training import HeadTraining
from ssma_learning.ros.poses import FrameSelector, pose_of
from ssma_learning.seg_train import SegCheckpointError, load_segmenter
from ssma_learning.segmentation import CLASS_NAMES
from ssma_learning.ssl import SelfSupervisedTrainer, SslConfig
from ssma_learning.stamp_guard import StampLimits
from ssma_msgs.msg import MobilityEstimate

#: frames and estimates held while the pose at their stamp is not known yet (~10 s of both at 10 Hz)
MAX_WAITING_EVENTS = 200
_FRAME, _ESTIMATE = 0, 1


class SslNode(CameraSegmenter):
    """A CameraSegmenter whose model is the online trainer's current head (``HeadTraining``),
    trained on the frames its ``FrameLabeler`` labels with the proprioceptive estimates."""

    def __init__(self):
        params = dict(rospy.get_param("~", {}))
        sections = {k: params.pop(k, None) for k in ("ssl", "projection", "bev")}
        ns = rospy.get_name()
        self.cfg = cfg = config_from_params(SslNodeConfig, params, ns)
        if not cfg.extractor:
            raise ConfigError(f"{ns}/extractor is required (a checkpoint of ssma train-cnn)")
        ssl_cfg = config_from_params(SslConfig, sections["ssl"], f"{ns}/ssl")
        proj_cfg = config_from_params(ProjectionConfig, sections["projection"], f"{ns}/projection")
        source = load_segmenter(cfg.extractor)  # SegCheckpointError names the path
        config = bev_config_from_params(source.bev)
        checkpoint_path = pathlib.Path(cfg.checkpoint_path or pathlib.Path(rospkg.get_ros_home()) / "ssl_node.pt")
        self.stats = collections.Counter()
        meta = {"extractor": cfg.extractor, "node": ns, "ssl_config": dataclasses.asdict(ssl_cfg)}
        trainer = SelfSupervisedTrainer(source.model, ssl_cfg)
        self.training = HeadTraining(
            trainer, config, checkpoint_path, meta, cfg.train_queue, cfg.train_budget, self.stats
        )
        # Labeling side: the pose timer's thread alone; the callbacks only push into `events`, under `lock`.
        self.lock = threading.Lock()
        self.poses = PoseHistory(max_gap=cfg.max_pose_gap)
        self.labeler = FrameLabeler(config, self.poses, proj_cfg)
        self.selector = FrameSelector(cfg.spacing, cfg.turn)
        self.events: list = []  # heap of (stamp, seq, kind, payload)
        self._seq = itertools.count()
        if cfg.resume and cfg.checkpoint_path and checkpoint_path.is_file():
            self.training.resume()
        super().__init__(
            config,
            cfg.ground_z,
            cfg.base_frame,
            cfg.mirror_average,
            StampLimits(cfg.max_stamp_age, cfg.max_stamp_lead),
            tf2_ros.Buffer(cache_time=rospy.Duration(30.0)),
        )
        self._jumps_handled = 0  # the guard's jumps_back that _restart has handled
        self.services = self.training.advertise()
        self._subscribe_camera()
        self.est_sub = rospy.Subscriber("mobility/proprio", MobilityEstimate, self.on_estimate, queue_size=50)

    @property
    def model(self):
        """The segmenter of the camera images: the newest copy of the head."""
        return self.training.model

    # ---- inputs ------------------------------------------------------------------------------

    def on_image(self, msg: Image) -> None:
        published = self.counts["published"]
        super().on_image(msg)  # segments with self.model: the newest copy of the head
        if self.counts["published"] > published:
            self._push(msg.header.stamp.to_sec(), _FRAME, msg)

    def on_estimate(self, msg: MobilityEstimate) -> None:
        self.stats["estimates"] += 1
        reason = estimate_problem(msg, self.training.trainer.num_classes, self.cfg.max_window)
        if not reason:
            reason, _ = self.guard.check(msg.header.stamp.to_sec())
            reason = reason and f"estimate_{reason}"
        if reason:
            self.stats[reason] += 1
            rospy.logwarn_throttle(5.0, f"ssl_node: estimate dropped ({reason})")
            return
        end = msg.header.stamp.to_sec()
        start = end - (msg.window_end - msg.window_start)  # float32 fields: only their difference
        self._push(end, _ESTIMATE, (start, end, int(msg.label), np.asarray(msg.probabilities, float)))

    def _push(self, stamp: float, kind: int, payload) -> None:
        with self.lock:
            heapq.heappush(self.events, (stamp, next(self._seq), kind, payload))
            if len(self.events) > MAX_WAITING_EVENTS:  # no pose for that long: the oldest input is lost
                kind = heapq.heappop(self.events)[2]
                self.stats["frames_without_pose" if kind == _FRAME else "estimates_without_pose"] += 1

    def sample_pose(self, _event=None) -> None:
        self.guard.now()  # the clock going back is noticed even while no input arrives
        if self.guard.jumps_back != self._jumps_handled:
            self._jumps_handled = self.guard.jumps_back
            self._restart()
        try:
            tf = self.tf_buffer.lookup_transform(self.cfg.map_frame, self.cfg.base_frame, rospy.Time(0))
        except tf2_ros.TransformException:
            self.stats["pose_lookups_failed"] += 1
            return
        t, tr = tf.header.stamp.to_sec(), tf.transform
        if self.poses.t_last is not None and t < self.poses.t_last - 1.0:
            self._restart()  # time went back: a looped bag or a restarted simulator
        self.poses.add(t, *pose_of(tr.translation, tr.rotation))
        self.training.queue_frames(self._drain())

    def _restart(self) -> None:
        rospy.logwarn("ssl_node: time went back; the frames waiting for labels are retired")
        self.training.queue_frames(self.labeler.flush())
        with self.lock:
            self.events.clear()
        self.selector.last = None

    def _ready(self) -> list:
        """The waiting inputs up to the newest pose, in stamp order."""
        ready = []
        with self.lock:
            while self.events and self.events[0][0] <= self.poses.t_last:
                ready.append(heapq.heappop(self.events))
        return ready

    def _drain(self) -> list:
        """Frames and estimates up to the newest pose, in stamp order, through the labeler."""
        retired = []
        for stamp, _, kind, payload in self._ready():
            if kind == _ESTIMATE:
                retired += self.labeler.add_estimate(*payload)
                continue
            pose = self.poses.at(stamp)
            if pose is None:
                self.stats["frames_without_pose"] += 1
            elif self.selector.keep(pose) and self.projector is not None:
                bev, valid = self.projector.project(rgb_of(payload))
                camera = (self.projector.camera_origin, self.projector.ground_z)
                retired += self.labeler.add_frame(stamp, (bev, valid), valid, pose, camera)
        return retired

    # ---- diagnostics and main loop -----------------------------------------------------------

    def publish_diagnostics(self, _event=None) -> None:
        training = self.training
        t = training.trainer
        skipped = sum(self.counts[k] for k in SKIP_REASONS) + sum(
            self.stats[k] for k in (*ESTIMATE_REASONS, *ESTIMATE_STAMP_REASONS)
        )
        status = DiagnosticStatus(name="ssma_learning: ssl_node", hardware_id="camera")
        ok = self.projector is not None and len(self.poses) > 0 and skipped == 0 and not training.paused
        status.level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
        if self.projector is None:
            status.message = "waiting for camera_info and TF"
        elif not len(self.poses):
            status.message = f"waiting for TF {self.cfg.map_frame} -> {self.cfg.base_frame}"
        else:
            status.message = "paused" if training.paused else "training"
        values = {
            **self.counts,
            "frames_to_labeler": self.labeler.stats["frames"],
            "frames_pending": len(self.labeler.pending),
            "frames_unlabeled": self.labeler.stats["unlabeled"],
            "train_queue": len(training.queue),
            "labeled_frames": t.frames_seen,
            "buffer": len(t.buffer),
            "steps": t.steps,
            "loss": "" if training.loss is None else f"{training.loss:.4f}",
            "update_ms": f"{training.update_ms:.1f}",
            "train_cpu_s": f"{training.cpu_s:.1f}",
            "inference_ms": f"{self.infer_ms:.1f}",
            "paused": str(training.paused).lower(),
            "autosaves": training.autosaves,
            "poses": len(self.poses),
            "pose_history_resets": self.poses.resets,  # time went back, a teleport or a gap
            "pose_gaps": self.poses.gaps,  # no pose for more than max_gap s
        }
        for name, pixels in zip(CLASS_NAMES, t.counts, strict=False):
            values[f"buffer_pixels_{name}"] = int(pixels)  # labeled pixels per class in the replay buffer
        for k in (
            "estimates",
            *ESTIMATE_REASONS,
            *ESTIMATE_STAMP_REASONS,
            "estimates_without_pose",
            "frames_without_pose",
        ):
            values[k] = self.stats[k]
        values["bad_camera_info"] = self.bad_camera_info
        values["time_jumped_back"] = self.guard.jumps_back
        values["max_stamp_age"] = f"{self.guard.limits.max_stamp_age:g}"
        values["max_stamp_lead"] = f"{self.guard.limits.max_stamp_lead:g}"
        values["resumed_from"] = training.resumed_from
        values["resumed_steps"] = "" if training.resumed_steps is None else training.resumed_steps
        for k in ("dropped_behind", "pose_lookups_failed"):
            values[k] = self.stats[k]
        status.values = [KeyValue(k, str(v)) for k, v in values.items()]
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = rospy.Time.now()
        self.diag_pub.publish(arr)

    def spin(self) -> None:
        while not rospy.is_shutdown() and rospy.Time.now().is_zero():
            rospy.rostime.wallsleep(0.05)  # wait for /clock
        # reset=True: a rospy timer without it dies when ROS time goes back (rosbag play --loop).
        self.timers = [
            rospy.Timer(rospy.Duration(1.0 / self.cfg.pose_rate), self.sample_pose, reset=True),
            rospy.Timer(rospy.Duration(1.0), self.publish_diagnostics, reset=True),
        ]
        if self.cfg.autosave_period > 0:
            autosave = rospy.Timer(rospy.Duration(self.cfg.autosave_period), self.training.autosave, reset=True)
            self.timers.append(autosave)
        self.training.start()
        rospy.spin()


def main() -> int:
    rospy.init_node("ssl_node")
    torch.set_num_threads(1)  # one core at most for the CNN: the simulator and the other nodes share the machine
    try:
        node = SslNode()
    except (ConfigError, ParamError, SegCheckpointError) as err:
        rospy.logfatal(f"ssl_node: {err}")
        return 2
    node.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
