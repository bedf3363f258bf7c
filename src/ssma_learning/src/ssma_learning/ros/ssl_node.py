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
  every ``~spacing`` m driven or ``~turn`` rad turned (ssl_command's FrameSelector). Malformed
  estimates (NaN, probabilities that are not a distribution, a label out of range, a window that
  is negative, longer than ``~max_window`` s or unstamped) are dropped and counted by reason.
- Training: frames the labeler retires queue for a worker thread (at most ``~train_queue``; when
  training falls behind or is paused, the oldest is dropped and counted in ``dropped_behind``). Per frame:
  ``trainer.add`` and its ``ssl/steps_per_frame`` Adam steps, then the thread sleeps so that it
  uses at most ``~train_budget`` of one core (its own CPU time), and a copy of the head becomes
  the model that segments the camera images.
- Outputs, for every camera image, from the current head: ``mobility/bev``, ``mobility/visual``,
  ``mobility/visual_probs`` exactly as visual_node (map_node consumes them; ``~map_geometry`` is
  written the same way); ``diagnostics`` at 1 Hz of ROS time.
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
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import heapq
import itertools
import math
import pathlib
import sys
import threading
import time

import numpy as np
import rospkg
import rospy
import tf2_ros
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger, TriggerResponse

from ssma_learning.config import ConfigError, from_mapping
from ssma_learning.label_projection import FrameLabeler, PoseHistory, ProjectionConfig
from ssma_learning.ros.ssl_command import FrameSelector, pose_of
from ssma_learning.ros.visual_node import SKIP_REASONS, ParamError, VisualNode, bev_config_from_params, rgb_of
from ssma_learning.seg_train import SegCheckpointError, load_segmenter
from ssma_learning.segmentation import CLASS_NAMES, MIRROR_AVERAGE
from ssma_learning.ssl import SelfSupervisedTrainer, SslConfig
from ssma_learning.stamp_guard import StampLimits
from ssma_msgs.msg import MobilityEstimate

#: frames and estimates held while the pose at their stamp is not known yet (~10 s of both at 10 Hz)
MAX_WAITING_EVENTS = 200
ESTIMATE_REASONS = ("nan_estimate", "bad_probabilities", "bad_label", "bad_window")
#: estimates refused for their stamp (StampGuard's reasons, prefixed)
ESTIMATE_STAMP_REASONS = ("estimate_no_clock", "estimate_stale_stamp", "estimate_future_stamp")
_FRAME, _ESTIMATE = 0, 1


@dataclasses.dataclass(frozen=True)
class SslNodeConfig:
    """ssl_node's own parameters (defaults here only; the trainer's and labeler's are theirs)."""

    extractor: str = ""  #: train-cnn checkpoint whose feature blocks are frozen (required)
    checkpoint_path: str = ""  #: where ~save, ~load and autosave go ("": $ROS_HOME/ssl_node.pt)
    autosave_period: float = 0.0  #: s of ROS time between automatic saves (0: off)
    #: load checkpoint_path at start when it exists (a respawned node goes on from its last
    #: save); only an explicit checkpoint_path, not the $ROS_HOME default another run may have left
    resume: bool = True
    map_frame: str = "map"  #: the pose history's fixed frame
    base_frame: str = "base_link"  #: the vehicle's frame, and the frame of the BEV outputs
    pose_rate: float = 50.0  #: Hz of ROS time at which TF map_frame -> base_frame is sampled
    #: s without a new pose after which the pose history starts afresh (no path is
    #: interpolated across a gap; ``PoseHistory.max_gap``); at least two pose periods
    max_pose_gap: float = 0.5
    spacing: float = 0.5  #: m driven between frames handed to the labeler (as ssma train-ssl)
    turn: float = 0.2  #: or rad turned
    ground_z: float = -0.17  #: m, flat ground in base_frame (base_link at axle height)
    max_window: float = 10.0  #: s, longest estimate window accepted
    train_budget: float = 0.5  #: share of one core the training thread may use (CPU time)
    train_queue: int = 32  #: labeled frames waiting for training at most (frames retire in bursts)
    mirror_average: bool = MIRROR_AVERAGE  #: as visual_node's ~mirror_average
    max_stamp_age: float = StampLimits.max_stamp_age  #: s; older images and estimates are dropped
    max_stamp_lead: float = StampLimits.max_stamp_lead  #: s; so are those stamped this far ahead

    def __post_init__(self):
        StampLimits(self.max_stamp_age, self.max_stamp_lead)  # ValueError names the field
        for name in ("pose_rate", "max_pose_gap", "spacing", "turn", "max_window", "autosave_period", "ground_z"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        if self.pose_rate <= 0 or self.spacing < 0 or self.turn < 0 or self.max_window <= 0:
            raise ValueError("pose_rate and max_window must be > 0, spacing and turn >= 0")
        if self.max_pose_gap < 2.0 / self.pose_rate:
            raise ValueError(
                f"max_pose_gap ({self.max_pose_gap} s) must be at least two periods of pose_rate "
                f"({self.pose_rate} Hz): every pose would start the history afresh"
            )
        if self.autosave_period < 0:
            raise ValueError(f"autosave_period must be >= 0 (0: off), got {self.autosave_period}")
        if not 0 < self.train_budget <= 1:
            raise ValueError(f"train_budget must be in (0, 1] (share of one core), got {self.train_budget}")
        if self.train_queue < 1:
            raise ValueError(f"train_queue must be >= 1, got {self.train_queue}")


def config_from_params(cls, mapping, namespace: str):
    """``from_mapping`` with errors naming the key as a parameter (``/node/ssl/lr``, not ``ssl.lr``)."""
    try:
        return from_mapping(cls, mapping, namespace)
    except ConfigError as err:
        raise ConfigError(str(err).replace(f"{namespace}.", f"{namespace}/")) from None


def estimate_problem(msg: MobilityEstimate, num_classes: int, max_window: float) -> str | None:
    """Why an estimate cannot label frames (one of ESTIMATE_REASONS), or None."""
    p = np.asarray(msg.probabilities, float)
    if not (np.isfinite(p).all() and math.isfinite(msg.window_start) and math.isfinite(msg.window_end)):
        return "nan_estimate"
    if len(p) != num_classes or (p < 0).any() or abs(p.sum() - 1.0) > 0.01:
        return "bad_probabilities"
    if msg.label >= num_classes:
        return "bad_label"
    if msg.header.stamp.is_zero() or not 0 <= msg.window_end - msg.window_start <= max_window:
        return "bad_window"
    return None


class SslNode(VisualNode):
    """A VisualNode whose model is the online trainer's current head.

    It inherits the camera handling (on_info, on_image, _check, _image) and sets the
    attributes those use; VisualNode's own __init__ is not called: it would load a fixed
    ~checkpoint."""

    def __init__(self):
        params = dict(rospy.get_param("~", {}))
        sections = {k: params.pop(k, None) for k in ("ssl", "projection", "bev", "map_geometry")}
        ns = rospy.get_name()
        self.cfg = cfg = config_from_params(SslNodeConfig, params, ns)
        if not cfg.extractor:
            raise ConfigError(f"{ns}/extractor is required (a checkpoint of ssma train-cnn)")
        ssl_cfg = config_from_params(SslConfig, sections["ssl"], f"{ns}/ssl")
        proj_cfg = config_from_params(ProjectionConfig, sections["projection"], f"{ns}/projection")
        source = load_segmenter(cfg.extractor)  # SegCheckpointError names the path
        self.config = bev_config_from_params(source.bev)
        self.ground_z, self.base_frame, self.mirror = cfg.ground_z, cfg.base_frame, cfg.mirror_average
        self.checkpoint_path = pathlib.Path(cfg.checkpoint_path or pathlib.Path(rospkg.get_ros_home()) / "ssl_node.pt")
        rospy.set_param(
            "~map_geometry",
            {
                "x_min": self.config.x_min,
                "y_min": -0.5 * self.config.cols * self.config.resolution,
                "resolution": self.config.resolution,
                "ground_z": float(cfg.ground_z),
            },
        )
        self.trainer = SelfSupervisedTrainer(source.model, ssl_cfg)
        self.model = self._predictor()
        self.meta = {"extractor": cfg.extractor, "node": ns, "ssl_config": dataclasses.asdict(ssl_cfg)}
        # Labeling side: the pose timer's thread alone; the callbacks only push into `events`, under `lock`.
        self.lock = threading.Lock()
        self.poses = PoseHistory(max_gap=cfg.max_pose_gap)
        self.labeler = FrameLabeler(self.config, self.poses, proj_cfg)
        self.selector = FrameSelector(cfg.spacing, cfg.turn)
        self.events: list = []  # heap of (stamp, seq, kind, payload)
        self._seq = itertools.count()
        # Training side (worker thread, services, autosave), under `trainer_lock`.
        self.trainer_lock = threading.Lock()
        self.train_cv = threading.Condition()
        self.train_queue: collections.deque = collections.deque()
        self.paused = False
        self.loss, self.update_ms, self.train_cpu_s, self.autosaves = None, 0.0, 0.0, 0
        self.stats = collections.Counter()
        self.resumed_from, self.resumed_steps = "", None
        if cfg.resume and cfg.checkpoint_path and self.checkpoint_path.is_file():
            self._resume()
        self._init_camera_state(StampLimits(cfg.max_stamp_age, cfg.max_stamp_lead))
        self._jumps_handled = 0  # the guard's jumps_back that _restart has handled
        self.tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.bev_pub = rospy.Publisher("mobility/bev", Image, queue_size=2)
        self.class_pub = rospy.Publisher("mobility/visual", Image, queue_size=2)
        self.prob_pub = rospy.Publisher("mobility/visual_probs", Image, queue_size=2)
        self.diag_pub = rospy.Publisher("diagnostics", DiagnosticArray, queue_size=2)
        self.services = [
            rospy.Service("~save", Trigger, self._on_save),
            rospy.Service("~load", Trigger, self._on_load),
            rospy.Service("~pause", Trigger, self._on_pause),
            rospy.Service("~resume", Trigger, self._on_resume),
        ]
        self.info_sub = rospy.Subscriber("camera/camera_info", CameraInfo, self.on_info, queue_size=1)
        self.image_sub = rospy.Subscriber("camera/image_raw", Image, self.on_image, queue_size=1, buff_size=2**24)
        self.est_sub = rospy.Subscriber("mobility/proprio", MobilityEstimate, self.on_estimate, queue_size=50)

    # ---- inputs ------------------------------------------------------------------------------

    def on_image(self, msg: Image) -> None:
        published = self.counts["published"]
        super().on_image(msg)  # segments with self.model: the newest copy of the head
        if self.counts["published"] > published:
            self._push(msg.header.stamp.to_sec(), _FRAME, msg)

    def on_estimate(self, msg: MobilityEstimate) -> None:
        self.stats["estimates"] += 1
        reason = estimate_problem(msg, self.trainer.num_classes, self.cfg.max_window)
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
        self._queue_for_training(self._drain())

    def _restart(self) -> None:
        rospy.logwarn("ssl_node: time went back; the frames waiting for labels are retired")
        self._queue_for_training(self.labeler.flush())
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

    # ---- training ----------------------------------------------------------------------------

    def _queue_for_training(self, frames) -> None:
        with self.train_cv:
            for frame in frames:
                self.train_queue.append(frame)
                if len(self.train_queue) > self.cfg.train_queue:
                    self.train_queue.popleft()
                    self.stats["dropped_behind"] += 1
            self.train_cv.notify()

    def _train_loop(self) -> None:
        while not rospy.is_shutdown():
            with self.train_cv:
                if not self.train_queue or self.paused:
                    self.train_cv.wait(0.5)
                    continue
                frame = self.train_queue.popleft()
            with self.trainer_lock:
                if self.paused:  # paused while this frame was taken: it waits with the others
                    with self.train_cv:
                        self.train_queue.appendleft(frame)
                    continue
                cpu, wall = time.thread_time(), time.perf_counter()
                if self.trainer.add(frame.payload[0], frame.mask):
                    self.loss = self.trainer.step()
                    self.model = self._predictor()
                cpu = time.thread_time() - cpu
                self.train_cpu_s += cpu
                self.update_ms = 0.8 * self.update_ms + 0.2 * (time.perf_counter() - wall) * 1e3
            time.sleep(cpu * (1.0 / self.cfg.train_budget - 1.0))  # wall time: the budget is CPU

    def _predictor(self):
        """A copy of the trainer's model for the camera thread: training never changes it mid-image."""
        model = copy.deepcopy(self.trainer.output_model).eval()
        for p in model.parameters():
            p.requires_grad_(False)
            p.grad = None
        return model

    # ---- services ----------------------------------------------------------------------------

    def save(self) -> str:
        with self.trainer_lock:
            meta = {**self.meta, "stamp": rospy.get_time(), "buffer": len(self.trainer.buffer)}
            path = self.trainer.save(self.checkpoint_path, self.config, meta)
            return f"saved {path}: {self.trainer.frames_seen} labeled frames, {self.trainer.steps} steps"

    def load(self) -> str:
        steps = self._load().get("steps", "?")
        return f"loaded {self.checkpoint_path} ({steps} steps when saved)"

    def _load(self) -> dict:
        """The head of ~checkpoint_path into the trainer; the file's meta."""
        loaded = load_segmenter(self.checkpoint_path)  # SegCheckpointError names the path
        if loaded.bev != self.config:
            raise SegCheckpointError(f"{self.checkpoint_path}: grid {loaded.bev} is not the node's {self.config}")
        new, current = loaded.model.state_dict(), self.trainer.model.state_dict()
        if new.keys() != current.keys() or any(new[k].shape != current[k].shape for k in current):
            raise SegCheckpointError(f"{self.checkpoint_path}: another segmenter architecture than ~extractor's")
        # The replay buffer holds the features of ~extractor: a head over other features cannot use it.
        if any(not torch.equal(new[k], current[k]) for k in current if k.startswith("features.")):
            raise SegCheckpointError(f"{self.checkpoint_path}: another feature extractor than ~extractor's")
        with self.trainer_lock:
            self.trainer.model.load_state_dict(new)
            c = self.trainer.config
            # Adam's moments belong to the head that was replaced.
            self.trainer.opt = torch.optim.Adam(self.trainer.head_params, lr=c.lr, weight_decay=c.weight_decay)
            self.trainer.reset_average()
            self.model = self._predictor()
        return loaded.meta

    def _on_save(self, _req) -> TriggerResponse:
        try:
            return TriggerResponse(True, self.save())
        except OSError as err:
            return TriggerResponse(False, f"cannot write {self.checkpoint_path}: {err}")

    def _on_load(self, _req) -> TriggerResponse:
        try:
            return TriggerResponse(True, self.load())
        except SegCheckpointError as err:
            return TriggerResponse(False, str(err))

    def _on_pause(self, _req) -> TriggerResponse:
        self.paused = True
        with self.trainer_lock:  # the update in progress ends before the answer
            steps = self.trainer.steps
        return TriggerResponse(True, f"paused after {steps} steps")

    def _on_resume(self, _req) -> TriggerResponse:
        with self.train_cv:
            self.paused = False
            self.train_cv.notify()
        return TriggerResponse(True, f"training resumed at {self.trainer.steps} steps")

    def _resume(self) -> None:
        """Loads ~checkpoint_path at start (a respawned node). SegCheckpointError when it does not fit."""
        try:
            meta = self._load()
        except SegCheckpointError as err:
            raise SegCheckpointError(f"cannot resume (~resume): {err}") from None
        self.resumed_from, self.resumed_steps = str(self.checkpoint_path), meta.get("steps")
        rospy.loginfo(
            f"ssl_node: resumed from {self.checkpoint_path} ({self.resumed_steps} steps, saved at "
            f"{meta.get('stamp', '?')} s of ROS time)"
        )

    def autosave(self, _event=None) -> None:
        try:
            self.save()
            self.autosaves += 1
        except OSError as err:
            rospy.logwarn_throttle(60.0, f"ssl_node: autosave to {self.checkpoint_path} failed: {err}")

    # ---- diagnostics and main loop -----------------------------------------------------------

    def publish_diagnostics(self, _event=None) -> None:
        t = self.trainer
        skipped = sum(self.counts[k] for k in SKIP_REASONS) + sum(
            self.stats[k] for k in (*ESTIMATE_REASONS, *ESTIMATE_STAMP_REASONS)
        )
        status = DiagnosticStatus(name="ssma_learning: ssl_node", hardware_id="camera")
        ok = self.projector is not None and len(self.poses) > 0 and skipped == 0 and not self.paused
        status.level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
        if self.projector is None:
            status.message = "waiting for camera_info and TF"
        elif not len(self.poses):
            status.message = f"waiting for TF {self.cfg.map_frame} -> {self.cfg.base_frame}"
        else:
            status.message = "paused" if self.paused else "training"
        values = {
            **self.counts,
            "frames_to_labeler": self.labeler.stats["frames"],
            "frames_pending": len(self.labeler.pending),
            "frames_unlabeled": self.labeler.stats["unlabeled"],
            "train_queue": len(self.train_queue),
            "labeled_frames": t.frames_seen,
            "buffer": len(t.buffer),
            "steps": t.steps,
            "loss": "" if self.loss is None else f"{self.loss:.4f}",
            "update_ms": f"{self.update_ms:.1f}",
            "train_cpu_s": f"{self.train_cpu_s:.1f}",
            "inference_ms": f"{self.infer_ms:.1f}",
            "paused": str(self.paused).lower(),
            "autosaves": self.autosaves,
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
        values["resumed_from"] = self.resumed_from
        values["resumed_steps"] = "" if self.resumed_steps is None else self.resumed_steps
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
            self.timers.append(rospy.Timer(rospy.Duration(self.cfg.autosave_period), self.autosave, reset=True))
        threading.Thread(target=self._train_loop, name="ssl_train", daemon=True).start()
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
