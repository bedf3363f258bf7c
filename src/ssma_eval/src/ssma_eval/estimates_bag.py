"""The estimates of a recorded run, written to a bag for the map replay (``ssma map-eval``).

One pass over a run's collect.bag:

- ``/tf`` and ``/tf_static`` are copied with their connection headers (``/tf_static`` stays
  latched); ``/clock`` is not: ``rosbag play --clock`` publishes the bag's time.
- ``/mobility/proprio`` (ssma_msgs/MobilityEstimate): the LSTM's online estimate, made the
  way proprio_node makes it: OnlineEstimator fed with every IMU and vehicle-state sample and
  asked every 1/proprio_rate s of bag time; the pose of base_link in ``proprio_frame`` at the
  window's middle from the bag's TF (the newest one when that is not available yet).
- ``/cnn/visual_probs`` and ``/combined/visual_probs`` (32FC3, frame base_link): the two
  segmenters on the bird's-eye view of the camera frames, the way visual_node makes them,
  for one frame every 1/visual_rate s (the CNN is the costly part; see VisualRate below).

The bag is written on the stamps' time line (the recording's receive times trail the stamps
by up to ~2 s under load; see stamp_order): each transform at its stamp, each estimate just
after the inputs and transforms of its stamp, so that ``rosbag play --clock`` delivers every
estimate after the transform map_node looks up for it, as a live system without latency would.

The run's messages in stamp order and its transforms are read by :mod:`ssma_eval.estimates_input`
(``stamp_order`` is importable from here too).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import pathlib
import sys
import time
import warnings

import numpy as np

from ssma_eval.estimates_input import _TfTrack, stamp_order
from ssma_learning.ros.messages import bev_geometry, mobility_estimate_msg, probs_image_msg, window_middle
from ssma_learning.vehicle import VEHICLE

#: Topics of the estimates bag.
PROPRIO_TOPIC = "/mobility/proprio"
VISUAL_TOPICS = {"cnn": "/cnn/visual_probs", "combined": "/combined/visual_probs"}


class EstimatesError(RuntimeError):
    """An input that cannot be used (missing or corrupt bag or checkpoint); the message names it."""


@dataclasses.dataclass(frozen=True)
class EstimatesConfig:
    proprio_rate: float = 10.0  #: Hz of bag time, proprio_node's ~rate
    #: Hz of camera frames segmented. Every BEV cell is seen in dozens of frames while the
    #: vehicle approaches it, and the map saturates camera evidence after a few, so 2 Hz
    #: builds the same map as 10 Hz at a fifth of the CNN time and bag size.
    visual_rate: float = 2.0
    proprio_frame: str = "odom"  #: proprio_node's ~frame_id
    base_frame: str = "base_link"  #: visual_node's ~base_frame
    ground_z: float = VEHICLE.ground_z  #: visual_node's ~ground_z (m, flat ground in base_link)
    batch: int = 8  #: BEV frames per CNN call
    #: s after its stamp a BEV is played: after the transform of its stamp (TF at 50 Hz),
    #: with a margin for map_node's TF listener at a fast replay
    visual_delay: float = 0.1
    max_lag: float = 3.0  #: s a message's bag time may trail its stamp (see stamp_order)
    #: s: a camera frame or an estimate's pose between two /tf messages farther apart than
    #: this is not written (counted in ``in_tf_gap``): a recorder under load drops transforms
    #: for seconds, and tf2 would place the frame on a straight line across the gap
    max_tf_gap: float = 0.5
    path_rate: float = 2.0  #: Hz of the driven path kept for the figure
    imu_topic: str = "/imu/data"
    state_topic: str = "/vehicle/state"
    image_topic: str = "/camera/image_raw"
    info_topic: str = "/camera/camera_info"


# ---- the parts of proprio_node and visual_node that make their messages --------------------
# (the messages themselves are built by ssma_learning.ros.messages, as the nodes build theirs)


def make_online_estimator(checkpoint: str | pathlib.Path, learning_config: str | pathlib.Path | None = None):
    """The OnlineEstimator proprio_node builds from ~checkpoint and ~learning_config."""
    from ssma_learning.checkpoint import load_checkpoint
    from ssma_learning.config import default_config_path, from_mapping, load_yaml
    from ssma_learning.labeling import GoNoGoLabeler, LabelerConfig
    from ssma_learning.online import OnlineConfig, OnlineEstimator

    config = load_yaml(learning_config if learning_config is not None else default_config_path())
    labeler = GoNoGoLabeler(from_mapping(LabelerConfig, config.get("labeler"), "labeler"))
    classifier = load_checkpoint(checkpoint)  # CheckpointError names the path
    return OnlineEstimator(classifier, labeler, OnlineConfig(rate=float(classifier.meta.get("rate", 100.0))))


def bev_probabilities(model, bevs: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """P(low, medium, high) per BEV cell (N, H, W, 3) little-endian float32, NaN where
    ``valid`` (N, H, W) is false: visual_node's mobility/visual_probs payload."""
    import torch

    from ssma_learning.segmentation import images_to_tensor

    with torch.no_grad():
        probs = model.probabilities(images_to_tensor(bevs)).permute(0, 2, 3, 1).numpy()
    probs = np.ascontiguousarray(probs, dtype="<f4")
    probs[~valid] = np.nan
    return probs


# ---- the replay of one bag -----------------------------------------------------------------


@dataclasses.dataclass
class EstimatesResult:
    bag: pathlib.Path
    start: float  #: s, bag time of the first message written
    end: float  #: s, bag time of the last
    counts: dict  #: messages written per topic; "late": input messages dropped (see stamp_order)
    geometry: dict  #: map_node visual/ parameters per visual map ("cnn", "combined")
    path_xy: np.ndarray  #: (N, 2) base_link in the map frame at path_rate
    wall_s: float


class _Writer:
    """The estimates of a stream of stamp-ordered messages, written to ``out``."""

    def __init__(
        self, out, estimator, models: dict, projectors: dict, config: EstimatesConfig, map_frame: str, poses=None
    ):
        self.out, self.estimator, self.models, self.projectors = out, estimator, models, projectors
        self.config, self.map_frame, self.poses = config, map_frame, poses
        self.track = _TfTrack()
        self.counts = {"/tf": 0, "/tf_static": 0, PROPRIO_TOPIC: 0, **{t: 0 for t in VISUAL_TOPICS.values()}}
        self.in_tf_gap = {"frames": 0, "estimates": 0}
        self.tf_without_pose = 0  #: /tf messages left out: the --poses file has no pose at their stamp
        self.tf_stamps: list[float] = []  # of every /tf message so far (stamp order)
        self.unbracketed: list[tuple] = []  # (stamp, msg) of frames newer than the newest /tf
        self.pending: list[tuple] = []  # (stamp, image) of frames waiting for the CNN
        self.path: list[tuple[float, float]] = []
        self.first = self.last = None
        self.next_tick = self.next_frame = self.next_path = None

    def _write(self, topic: str, msg, t: float, header=None) -> None:
        import rospy

        self.out.write(topic, msg, rospy.Time.from_sec(max(t, 0.0)), connection_header=header)
        self.counts[topic] += 1
        self.first = t if self.first is None else min(self.first, t)
        self.last = t if self.last is None else max(self.last, t)

    def add(self, stamp: float, topic: str, msg, t, header) -> None:
        from ssma_learning.online import STATE_FIELDS

        cfg = self.config
        if math.isfinite(stamp):
            # proprio_node's timer: at each tick, the estimate of what has arrived by then
            if self.next_tick is None:
                self.next_tick = stamp
            while stamp >= self.next_tick:
                est = self.estimator.estimate()
                if est is not None and self._in_tf_gap(window_middle(est)):
                    self.in_tf_gap["estimates"] += 1
                elif est is not None:
                    out = mobility_estimate_msg(est, cfg.proprio_frame)
                    self._pose_at(window_middle(est), out.pose)
                    self._write(PROPRIO_TOPIC, out, self.next_tick)
                self.next_tick += 1.0 / cfg.proprio_rate
        if topic == "/tf_static":
            self.track.add(msg, True)
            self._write(topic, msg, t.to_sec(), header)
        elif topic == "/tf":
            if self.poses is not None and not self._replace_base(msg):
                self.tf_without_pose += 1
                return
            self.tf_stamps.append(stamp)
            while self.unbracketed and self.unbracketed[0][0] <= stamp:
                frame_stamp, image = self.unbracketed.pop(0)
                if self._in_tf_gap(frame_stamp):
                    self.in_tf_gap["frames"] += 1
                else:
                    self._add_image(frame_stamp, image)
            self.track.add(msg, False)
            self._write(topic, msg, stamp, header)  # at its stamp: the replay's clock is the stamps'
            if self.next_path is None or stamp >= self.next_path:
                xy = self.track.xy(self.map_frame, cfg.base_frame, stamp)
                if xy is not None:
                    self.path.append(xy)
                    self.next_path = stamp + 1.0 / cfg.path_rate
        elif topic == cfg.imu_topic:
            a, w, q = msg.linear_acceleration, msg.angular_velocity, msg.orientation
            self.estimator.add_imu(stamp, (a.x, a.y, a.z), (w.x, w.y, w.z), (q.x, q.y, q.z, q.w))
        elif topic == cfg.state_topic:
            fields = {f: getattr(msg, f) for f in STATE_FIELDS}
            fields["wheel_rpm"] = tuple(msg.wheel_rpm)
            self.estimator.add_state(stamp, fields)
        elif topic == cfg.image_topic:
            if not self.tf_stamps or stamp - self.tf_stamps[-1] > cfg.max_tf_gap:
                self.in_tf_gap["frames"] += 1  # in a gap whatever comes next
            else:
                self.unbracketed.append((stamp, msg))  # until the next /tf tells

    def _replace_base(self, msg) -> bool:
        """odom -> base_link of a /tf message set to the --poses file's pose at its stamp;
        False when the file has none there (the message is not written)."""
        for tf in msg.transforms:
            if tf.header.frame_id.lstrip("/") != self.config.proprio_frame or tf.child_frame_id.lstrip("/") != (
                self.config.base_frame
            ):
                continue
            pose = self.poses.at(tf.header.stamp.to_sec())
            if pose is None:
                return False
            (x, y, z), (qx, qy, qz, qw) = pose
            t, r = tf.transform.translation, tf.transform.rotation
            t.x, t.y, t.z, r.x, r.y, r.z, r.w = map(float, (x, y, z, qx, qy, qz, qw))
        return True

    def _in_tf_gap(self, stamp: float) -> bool:
        """Whether the /tf messages on either side of ``stamp`` are more than max_tf_gap s
        apart (False past the newest: not known yet, tf2 gives the newest)."""
        i = bisect.bisect_left(self.tf_stamps, stamp)
        if i == len(self.tf_stamps) or self.tf_stamps[i] == stamp:
            return False
        return i == 0 or self.tf_stamps[i] - self.tf_stamps[i - 1] > self.config.max_tf_gap

    def _add_image(self, stamp: float, msg) -> None:
        projector = next(iter(self.projectors.values()))
        if msg.encoding not in ("rgb8", "bgr8") or (msg.width, msg.height) != (projector.width, projector.height):
            return
        period = 1.0 / self.config.visual_rate
        # The first frame at or after each tick of a visual_rate grid.
        if self.next_frame is not None and stamp < self.next_frame:
            return
        self.next_frame = stamp + period if self.next_frame is None else self.next_frame + period
        while self.next_frame <= stamp:
            self.next_frame += period
        img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)[:, : msg.width * 3]
        img = img.reshape(msg.height, msg.width, 3)
        self.pending.append((stamp, np.ascontiguousarray(img[..., ::-1] if msg.encoding == "bgr8" else img)))
        if len(self.pending) >= self.config.batch:
            self.flush()

    def flush(self) -> None:
        """Segments the pending frames; each is written visual_delay after its stamp, when
        the transforms of its stamp have been played."""
        import rospy

        if not self.pending:
            return
        for key, projector in self.projectors.items():
            warped = [projector.project(img) for _, img in self.pending]
            bevs = np.stack([b for b, _ in warped])
            valid = np.stack([v for _, v in warped])
            for name, seg in self.models.items():
                if dataclasses.astuple(seg.bev) != key:
                    continue
                probs = bev_probabilities(seg.model, bevs, valid)
                for (stamp, _), p in zip(self.pending, probs, strict=True):
                    msg = probs_image_msg(rospy.Time.from_sec(stamp), self.config.base_frame, p)
                    self._write(VISUAL_TOPICS[name], msg, stamp + self.config.visual_delay)
        self.pending.clear()

    def _pose_at(self, stamp: float, pose) -> None:
        self.track.pose_at(self.config.proprio_frame, self.config.base_frame, stamp, pose)


def _load_segmenters(paths: dict[str, pathlib.Path]) -> dict:
    from ssma_learning.seg_train import SegCheckpointError, load_segmenter

    out = {}
    for name, path in paths.items():
        try:
            out[name] = load_segmenter(path)
        except SegCheckpointError as err:
            raise EstimatesError(f"--{name.replace('_', '-')} checkpoint: {err}") from err
    return out


def write_estimates_bag(
    collect_bag: pathlib.Path,
    out_bag: pathlib.Path,
    lstm: pathlib.Path,
    segmenters: dict[str, pathlib.Path],
    config: EstimatesConfig | None = None,
    map_frame: str = "map",
    progress=None,
    poses=None,
) -> EstimatesResult:
    """Writes ``out_bag`` from ``collect_bag``; ``segmenters`` maps "cnn" and "combined" to
    checkpoints; ``poses`` (a :class:`ssma_learning.pose_file.PoseFile`): odom -> base_link from
    it instead of the bag's (a /tf message at a stamp it has no pose for is left out).
    ``progress(bag_time, start, end)`` is called about every 10 s of bag time."""
    import rosbag

    from ssma_learning.bev import BevProjector
    from ssma_learning.checkpoint import CheckpointError
    from ssma_learning.ros.bag_source import BagReadError, read_camera_geometry

    config = config or EstimatesConfig()
    t_wall = time.monotonic()
    if not collect_bag.is_file():
        raise EstimatesError(f"{collect_bag}: no such bag")
    try:
        estimator = make_online_estimator(lstm)
    except CheckpointError as err:
        raise EstimatesError(f"--lstm checkpoint: {err}") from err
    models = _load_segmenters(segmenters)
    try:
        K, size, T = read_camera_geometry(collect_bag, config.info_topic, config.base_frame)
    except BagReadError as err:
        raise EstimatesError(str(err)) from err
    projectors, geometry = {}, {}
    for name, seg in models.items():
        key = dataclasses.astuple(seg.bev)
        if key not in projectors:
            projectors[key] = BevProjector(K, T, size, seg.bev, ground_z=config.ground_z)
        geometry[name] = bev_geometry(seg.bev, config.ground_z)

    try:
        src = rosbag.Bag(str(collect_bag), "r")
    except Exception as err:  # rosbag raises many kinds for a corrupt or truncated file
        raise EstimatesError(f"{collect_bag}: cannot read the bag ({type(err).__name__}: {err})") from err
    out_bag.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_bag.with_name(out_bag.name + ".tmp")
    start_time, end_time = src.get_start_time(), src.get_end_time()
    topics = ["/tf", "/tf_static", config.imu_topic, config.state_topic, config.image_topic]
    late: dict[str, int] = {}
    next_progress = start_time
    try:
        with src, rosbag.Bag(str(tmp), "w", compression="lz4") as out, warnings.catch_warnings():
            # The bag's messages are of classes generated from its own definitions; tf2 warns
            # that they are not geometry_msgs' and then reads them just the same.
            warnings.filterwarnings("ignore", message="(translation|rotation) should be of type")
            writer = _Writer(out, estimator, models, projectors, config, map_frame, poses)
            messages = src.read_messages(topics=topics, return_connection_header=True)
            for stamp, topic, msg, t, header in stamp_order(messages, config.max_lag, late):
                writer.add(stamp, topic, msg, t, header)
                if progress is not None and t.to_sec() >= next_progress:
                    progress(t.to_sec(), start_time, end_time)
                    next_progress += 10.0
            writer.flush()
    except Exception as err:
        tmp.unlink(missing_ok=True)
        raise EstimatesError(f"{collect_bag}: cannot replay ({type(err).__name__}: {err})") from err
    tmp.replace(out_bag)
    counts = dict(writer.counts, late=late, in_tf_gap=writer.in_tf_gap, tf_without_pose=writer.tf_without_pose)
    if counts[PROPRIO_TOPIC] == 0:
        print(f"ssma map-eval: warning: no LSTM estimate from {collect_bag} (too short?)", file=sys.stderr)
    return EstimatesResult(
        out_bag,
        writer.first if writer.first is not None else math.nan,
        writer.last if writer.last is not None else math.nan,
        counts,
        geometry,
        np.asarray(writer.path, float).reshape(-1, 2),
        time.monotonic() - t_wall,
    )
