"""A recorded drive replayed in time order through proprio_node's estimator.

Shared by ``ssma train-ssl`` and ``ssma score-lstm``: IMU and vehicle state feed an
``OnlineEstimator`` asked for an estimate at a fixed rate of the data's time, as
proprio_node's timer asks; odometry gives the poses, camera images are decoded on demand.
"""

from __future__ import annotations

import pathlib

import numpy as np

from ssma_learning.ros.poses import pose6, pose_of


def make_estimator(lstm_path: pathlib.Path):
    """The OnlineEstimator proprio_node builds: the checkpoint's classifier, learning.yaml's labeler."""
    from ssma_learning.checkpoint import load_checkpoint
    from ssma_learning.config import default_config_path, from_mapping, load_yaml
    from ssma_learning.labeling import GoNoGoLabeler, LabelerConfig
    from ssma_learning.online import OnlineConfig, OnlineEstimator

    classifier = load_checkpoint(lstm_path)  # CheckpointError names the path
    config = load_yaml(default_config_path())
    labeler = GoNoGoLabeler(from_mapping(LabelerConfig, config.get("labeler"), "labeler"))
    return OnlineEstimator(classifier, labeler, OnlineConfig(rate=float(classifier.meta.get("rate", 100.0))))


def replay_drive(
    bag_path: pathlib.Path,
    estimator,
    rate: float = 10.0,
    images: bool = True,
    imu_topic: str = "/imu/data",
    state_topic: str = "/vehicle/state",
    odom_topic: str = "/ground_truth/odom",
    image_topic: str = "/camera/image_raw",
    poses=None,
):
    """Replays a bag in recorded order; yields (kind, stamp, value):

    - ("pose", t, (x, y, yaw, z, roll, pitch)) for every odometry message (with ``poses``, a
      :class:`ssma_learning.pose_file.PoseFile`: its pose at the message's stamp instead, and
      nothing where it has none),
    - ("image", t, decode) for every camera image, ``decode()`` giving the RGB array (images
      are deserialised only when asked for: most are skipped),
    - ("estimate", t, Estimate) at ``rate`` Hz of IMU time, as proprio_node's timer asks.
    """
    from ssma_learning.online import STATE_FIELDS
    from ssma_learning.ros.bag_source import open_bag

    topics = [imu_topic, state_topic, odom_topic] + ([image_topic] if images else [])
    period, next_tick = 1.0 / rate, None
    bag = open_bag(bag_path)  # BagReadError names the path and what is wrong
    with bag:
        for topic, raw, _ in bag.read_messages(topics=topics, raw=True):
            pytype = raw[4]
            if topic == image_topic:
                msg = pytype()
                msg.deserialize(raw[1])
                yield "image", msg.header.stamp.to_sec(), _decoder(msg)
                continue
            msg = pytype()
            msg.deserialize(raw[1])
            t = msg.header.stamp.to_sec()
            if topic == odom_topic:
                if poses is None:
                    p = msg.pose.pose
                    yield "pose", t, pose_of(p.position, p.orientation)
                elif (pose := poses.at(t)) is not None:
                    yield "pose", t, pose6(*pose)
            elif topic == state_topic:
                fields = {f: getattr(msg, f) for f in STATE_FIELDS}
                fields["wheel_rpm"] = tuple(msg.wheel_rpm)
                estimator.add_state(t, fields)
            else:
                a, w, q = msg.linear_acceleration, msg.angular_velocity, msg.orientation
                estimator.add_imu(t, (a.x, a.y, a.z), (w.x, w.y, w.z), (q.x, q.y, q.z, q.w))
                if next_tick is None or t < next_tick - 10 * period:  # first sample, or time went back
                    next_tick = t
                if t >= next_tick:
                    next_tick = next_tick + period if t < next_tick + period else t + period  # no burst after a gap
                    est = estimator.estimate()
                    if est is not None:
                        yield "estimate", t, est


def _decoder(msg):
    """The image's RGB array, decoded on demand (None for encodings other than rgb8/bgr8)."""

    def decode():
        if msg.encoding not in ("rgb8", "bgr8") or msg.height == 0:
            return None
        img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3)
        return img if msg.encoding == "rgb8" else img[..., ::-1]

    return decode
