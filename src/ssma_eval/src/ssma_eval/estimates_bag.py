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

Each estimate is written at the bag time at which its inputs were complete, so a replay
delivers it after the transforms it needs.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import sys
import time
import warnings

import numpy as np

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
    ground_z: float = -0.17  #: visual_node's ~ground_z (m, flat ground in base_link)
    batch: int = 8  #: BEV frames per CNN call
    path_rate: float = 2.0  #: Hz of the driven path kept for the figure
    imu_topic: str = "/imu/data"
    state_topic: str = "/vehicle/state"
    image_topic: str = "/camera/image_raw"
    info_topic: str = "/camera/camera_info"


# ---- the parts of proprio_node and visual_node that make their messages --------------------
# (ROS nodes and this replay share them; proprio_node/visual_node can call these.)


def make_online_estimator(checkpoint: str | pathlib.Path, learning_config: str | pathlib.Path | None = None):
    """The OnlineEstimator proprio_node builds from ~checkpoint and ~learning_config."""
    from ssma_learning.config import default_config_path, from_mapping, load_yaml
    from ssma_learning.labeling import GoNoGoLabeler, LabelerConfig
    from ssma_learning.checkpoint import load_checkpoint
    from ssma_learning.online import OnlineConfig, OnlineEstimator

    config = load_yaml(learning_config if learning_config is not None else default_config_path())
    labeler = GoNoGoLabeler(from_mapping(LabelerConfig, config.get("labeler"), "labeler"))
    classifier = load_checkpoint(checkpoint)  # CheckpointError names the path
    return OnlineEstimator(classifier, labeler, OnlineConfig(rate=float(classifier.meta.get("rate", 100.0))))


def mobility_estimate_msg(est, frame_id: str, pose_at):
    """ssma_msgs/MobilityEstimate of an online Estimate; ``pose_at(stamp, pose)`` fills the
    pose of base_link in ``frame_id`` at the window's middle."""
    import rospy
    from ssma_msgs.msg import MobilityEstimate

    msg = MobilityEstimate()
    msg.header.stamp = rospy.Time.from_sec(est.stamp)
    msg.header.frame_id = frame_id
    msg.label = est.label
    msg.probabilities = [float(p) for p in est.probabilities]
    msg.window_start = est.window_start
    msg.window_end = est.stamp
    pose_at(0.5 * (est.window_start + est.stamp), msg.pose)
    return msg


def bev_probabilities(model, bevs: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """P(low, medium, high) per BEV cell (N, H, W, 3) little-endian float32, NaN where
    ``valid`` (N, H, W) is false: visual_node's mobility/visual_probs payload."""
    import torch

    from ssma_learning.segmentation import images_to_tensor

    with torch.no_grad():
        probs = model(images_to_tensor(bevs)).softmax(dim=1).permute(0, 2, 3, 1).numpy()
    probs = np.ascontiguousarray(probs, dtype="<f4")
    probs[~valid] = np.nan
    return probs


def probs_image_msg(stamp, frame_id: str, probs: np.ndarray):
    """sensor_msgs/Image 32FC3 of one (H, W, 3) float32 probability image."""
    from sensor_msgs.msg import Image

    out = Image()
    out.header.stamp = stamp
    out.header.frame_id = frame_id
    out.height, out.width = probs.shape[:2]
    out.encoding = "32FC3"
    out.is_bigendian = 0
    out.step = out.width * 12
    out.data = np.ascontiguousarray(probs, dtype="<f4").tobytes()
    return out


def map_geometry(bev, ground_z: float) -> dict[str, float]:
    """map_node's ``visual/`` parameters for a BEV grid (visual_node's ~map_geometry)."""
    return {
        "resolution": float(bev.resolution),
        "x_min": float(bev.x_min),
        "y_min": -0.5 * bev.cols * bev.resolution,
        "ground_z": float(ground_z),
    }


# ---- the replay of one bag -----------------------------------------------------------------


class _TfTrack:
    """The bag's transforms, for the estimates' poses and the driven path."""

    def __init__(self):
        import rospy
        import tf2_py

        self.buffer = tf2_py.BufferCore(rospy.Duration(60.0))

    def add(self, msg, static: bool) -> None:
        for tf in msg.transforms:
            if static:
                self.buffer.set_transform_static(tf, "bag")
            else:
                self.buffer.set_transform(tf, "bag")

    def pose_at(self, target: str, source: str, stamp: float, out) -> None:
        """proprio_node._pose_at: the pose at ``stamp``, else the newest, else identity."""
        import rospy
        import tf2_py

        try:
            tf = self.buffer.lookup_transform_core(target, source, rospy.Time.from_sec(stamp))
        except (tf2_py.LookupException, tf2_py.ExtrapolationException, tf2_py.ConnectivityException):
            try:
                tf = self.buffer.lookup_transform_core(target, source, rospy.Time(0))
            except tf2_py.TransformException:
                out.orientation.w = 1.0
                return
        t = tf.transform
        out.position.x, out.position.y, out.position.z = t.translation.x, t.translation.y, t.translation.z
        out.orientation = t.rotation

    def xy(self, target: str, source: str, stamp: float) -> tuple[float, float] | None:
        import rospy
        import tf2_py

        try:
            t = self.buffer.lookup_transform_core(target, source, rospy.Time.from_sec(stamp)).transform.translation
        except tf2_py.TransformException:
            return None
        return t.x, t.y


@dataclasses.dataclass
class EstimatesResult:
    bag: pathlib.Path
    start: float  #: s, bag time of the first message written
    end: float  #: s, bag time of the last
    counts: dict  #: messages written per topic
    geometry: dict  #: map_node visual/ parameters per visual topic's map ("cnn", "combined")
    path_xy: np.ndarray  #: (N, 2) base_link in the map frame at path_rate
    wall_s: float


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
) -> EstimatesResult:
    """Writes ``out_bag`` from ``collect_bag``; ``segmenters`` maps "cnn" and "combined" to
    checkpoints. ``progress(bag_time, start, end)`` is called now and then."""
    import rosbag
    import rospy

    from ssma_learning.bev import BevProjector
    from ssma_learning.checkpoint import CheckpointError
    from ssma_learning.online import STATE_FIELDS
    from ssma_learning.ros.bag_source import BagReadError, read_camera_geometry

    config = config or EstimatesConfig()
    t_wall = time.monotonic()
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
        geometry[name] = map_geometry(seg.bev, config.ground_z)

    track = _TfTrack()
    counts = {"/tf": 0, "/tf_static": 0, PROPRIO_TOPIC: 0, **{t: 0 for t in VISUAL_TOPICS.values()}}
    pending: list[tuple] = []  # (bag time, stamp, image) of frames waiting for the CNN
    path = []
    first = last = None
    next_tick = next_frame = next_path = None
    frame_period = 1.0 / config.visual_rate
    topics = ["/tf", "/tf_static", config.imu_topic, config.state_topic, config.image_topic]

    def flush(out) -> None:
        if not pending:
            return
        for key, projector in projectors.items():
            warped = [projector.project(img) for _, _, img in pending]
            bevs = np.stack([b for b, _ in warped])
            valid = np.stack([v for _, v in warped])
            for name, seg in models.items():
                if dataclasses.astuple(seg.bev) != key:
                    continue
                probs = bev_probabilities(seg.model, bevs, valid)
                for (t, stamp, _), p in zip(pending, probs):
                    out.write(VISUAL_TOPICS[name], probs_image_msg(stamp, config.base_frame, p), t)
                    counts[VISUAL_TOPICS[name]] += 1
        pending.clear()

    def pose_at(stamp, pose):
        track.pose_at(config.proprio_frame, config.base_frame, stamp, pose)

    try:
        src = rosbag.Bag(str(collect_bag), "r")
    except Exception as err:  # rosbag raises many kinds for a corrupt or truncated file
        raise EstimatesError(f"{collect_bag}: cannot read the bag ({type(err).__name__}: {err})") from err
    out_bag.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_bag.with_name(out_bag.name + ".tmp")
    start_time, end_time = src.get_start_time(), src.get_end_time()
    try:
        with src, rosbag.Bag(str(tmp), "w", compression="lz4") as out, warnings.catch_warnings():
            # The bag's messages are of classes generated from its own definitions; tf2 warns
            # that they are not geometry_msgs' and then reads them just the same.
            warnings.filterwarnings("ignore", message="(translation|rotation) should be of type")
            for topic, msg, t, header in src.read_messages(topics=topics, return_connection_header=True):
                now = t.to_sec()
                first = now if first is None else first
                last = now
                # proprio_node's timer: estimates from what had arrived by each tick
                if next_tick is None:
                    next_tick = now
                while now >= next_tick:
                    est = estimator.estimate()
                    if est is not None:
                        out.write(PROPRIO_TOPIC, mobility_estimate_msg(est, config.proprio_frame, pose_at),
                                  rospy.Time.from_sec(next_tick))
                        counts[PROPRIO_TOPIC] += 1
                    next_tick += 1.0 / config.proprio_rate
                if topic in ("/tf", "/tf_static"):
                    track.add(msg, topic == "/tf_static")
                    out.write(topic, msg, t, connection_header=header)
                    counts[topic] += 1
                    if next_path is None or now >= next_path:
                        xy = track.xy(map_frame, config.base_frame, now)
                        if xy is not None:
                            path.append(xy)
                            next_path = now + 1.0 / config.path_rate
                elif topic == config.imu_topic:
                    a, w, q = msg.linear_acceleration, msg.angular_velocity, msg.orientation
                    estimator.add_imu(
                        msg.header.stamp.to_sec(), (a.x, a.y, a.z), (w.x, w.y, w.z), (q.x, q.y, q.z, q.w)
                    )
                elif topic == config.state_topic:
                    fields = {f: getattr(msg, f) for f in STATE_FIELDS}
                    fields["wheel_rpm"] = tuple(msg.wheel_rpm)
                    estimator.add_state(msg.header.stamp.to_sec(), fields)
                elif topic == config.image_topic:
                    stamp = msg.header.stamp.to_sec()
                    if msg.encoding not in ("rgb8", "bgr8") or (msg.width, msg.height) != size:
                        continue
                    # The first frame at or after each tick of a visual_rate grid.
                    if next_frame is not None and stamp < next_frame:
                        continue
                    next_frame = stamp + frame_period if next_frame is None else next_frame + frame_period
                    while next_frame <= stamp:
                        next_frame += frame_period
                    img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)[:, : msg.width * 3]
                    img = img.reshape(msg.height, msg.width, 3)
                    if msg.encoding == "bgr8":
                        img = img[..., ::-1]
                    pending.append((t, msg.header.stamp, np.ascontiguousarray(img)))
                    if len(pending) >= config.batch:
                        flush(out)
                        if progress is not None:
                            progress(now, start_time, end_time)
            flush(out)
    except EstimatesError:
        raise
    except Exception as err:
        tmp.unlink(missing_ok=True)
        raise EstimatesError(f"{collect_bag}: cannot replay ({type(err).__name__}: {err})") from err
    tmp.replace(out_bag)
    if counts[PROPRIO_TOPIC] == 0:
        print(f"map-eval: warning: no LSTM estimate from {collect_bag} (too short?)", file=sys.stderr)
    return EstimatesResult(
        out_bag,
        first if first is not None else math.nan,
        last if last is not None else math.nan,
        counts,
        geometry,
        np.asarray(path, float).reshape(-1, 2),
        time.monotonic() - t_wall,
    )
