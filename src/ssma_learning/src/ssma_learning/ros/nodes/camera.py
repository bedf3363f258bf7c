"""The camera side that visual_node and ssl_node share: camera image -> bird's-eye view ->
segmentation -> ``mobility/bev``, ``mobility/visual``, ``mobility/visual_probs``, and the
grid's geometry on ``mobility/visual_geometry``.

``CameraSegmenter`` is their base: it builds the ``BevProjector`` from CameraInfo and the
camera's TF, checks every image (``SKIP_REASONS``, counted by name), segments it with the
subclass's ``model`` and publishes the three images (see visual_node for their layout).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import rospy
import tf2_ros
import torch
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import MapMetaData
from sensor_msgs.msg import CameraInfo, Image

from ssma_learning.bev import BevConfig, BevProjector
from ssma_learning.ros.bag_source import transform_matrix
from ssma_learning.ros.messages import image_msg, visual_geometry_msg
from ssma_learning.segmentation import images_to_tensor
from ssma_learning.stamp_guard import StampGuard, StampLimits

INVALID = 255
SKIP_REASONS = (
    "wrong_encoding",
    "empty_image",
    "bad_layout",
    "no_clock",
    "stale_stamp",
    "future_stamp",
    "no_camera_info",
    "no_transform",
    "size_mismatch",
)


class ParamError(ValueError):
    """A parameter with a bad value; the message names its key."""


def bev_config_from_params(default: BevConfig) -> BevConfig:
    """~bev/* over ``default``; every value must be a finite number, sizes positive."""
    values = {}
    for f in dataclasses.fields(BevConfig):
        key = f"~bev/{f.name}"
        v = rospy.get_param(key, getattr(default, f.name))
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParamError(f"{rospy.resolve_name(key)} must be a finite number, got {v!r}")
        if f.name != "x_min" and v <= 0:
            raise ParamError(f"{rospy.resolve_name(key)} must be > 0, got {v!r}")
        values[f.name] = float(v)
    cfg = BevConfig(**values)
    if cfg.rows < 1 or cfg.cols < 1:
        raise ParamError(f"{rospy.resolve_name('~bev/resolution')} ({cfg.resolution}) is coarser than the grid")
    return cfg


def stamp_limits_from_params() -> StampLimits:
    """~max_stamp_age and ~max_stamp_lead over StampLimits' defaults; finite numbers > 0."""
    values = {}
    for name in ("max_stamp_age", "max_stamp_lead"):
        v = rospy.get_param(f"~{name}", getattr(StampLimits, name))
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise ParamError(f"{rospy.resolve_name('~' + name)} must be a finite number > 0, got {v!r}")
        values[name] = float(v)
    return StampLimits(**values)


def rgb_of(msg: Image) -> np.ndarray:
    """The RGB array of an rgb8/bgr8 image that CameraSegmenter._check accepted."""
    img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)[:, : msg.width * 3]
    img = img.reshape(msg.height, msg.width, 3)
    return np.ascontiguousarray(img[..., ::-1] if msg.encoding == "bgr8" else img)


class CameraSegmenter:
    """Segments every usable camera image with ``self.model`` (which the subclass provides:
    an attribute or a property, read once per image) on the grid ``config``.

    ``__init__`` starts the TF listener on ``tf_buffer``, advertises the outputs and
    ``diagnostics`` and publishes the grid's geometry (latched ``mobility/visual_geometry``,
    which map_node places the probabilities with); ``_subscribe_camera`` (called by the subclass once it is ready for
    images) subscribes ``camera/camera_info`` and ``camera/image_raw``."""

    def __init__(
        self,
        config: BevConfig,
        ground_z: float,
        base_frame: str,
        mirror: bool,
        limits: StampLimits,
        tf_buffer: tf2_ros.Buffer,
    ):
        self.config, self.ground_z, self.base_frame, self.mirror = config, ground_z, base_frame, mirror
        # What the camera handling (on_info, on_image, _check) reads and counts.
        self.projector = None
        self.projector_key = None
        self.info_seen = False
        self.counts = {"received": 0, "published": 0, **{k: 0 for k in SKIP_REASONS}}
        self.bad_camera_info = 0
        self.infer_ms = 0.0
        self.guard = StampGuard(limits, rospy.get_time)
        self.tf_buffer = tf_buffer
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.bev_pub = rospy.Publisher("mobility/bev", Image, queue_size=2)
        self.class_pub = rospy.Publisher("mobility/visual", Image, queue_size=2)
        # what map_node takes: 100 (20 MB of 128x128 BEVs) so that a map in stamp order loses none
        self.prob_pub = rospy.Publisher("mobility/visual_probs", Image, queue_size=100)
        self.diag_pub = rospy.Publisher("diagnostics", DiagnosticArray, queue_size=2)
        self.geometry_pub = rospy.Publisher("mobility/visual_geometry", MapMetaData, queue_size=1, latch=True)
        self.geometry_pub.publish(visual_geometry_msg(config, ground_z, rospy.Time.now()))

    def _subscribe_camera(self, queue: int = 1) -> None:
        """``queue``: images held while one is segmented. 1: when inference falls behind, the newest
        frame wins over a growing backlog (a live camera); more: none is lost, for a simulator in
        lockstep whose map waits for every frame (ssma navigate's aware arm)."""
        self.info_sub = rospy.Subscriber("camera/camera_info", CameraInfo, self.on_info, queue_size=queue)
        self.image_sub = rospy.Subscriber(
            "camera/image_raw", Image, self.on_image, queue_size=queue, buff_size=2**24 * min(queue, 8)
        )

    def on_info(self, info: CameraInfo) -> None:
        key = (tuple(info.K), info.width, info.height, info.header.frame_id)
        if key == self.projector_key:
            return
        k = np.asarray(info.K, float)
        if info.width == 0 or info.height == 0 or not np.isfinite(k).all() or not (k[0] > 0 and k[4] > 0):
            self.bad_camera_info += 1
            rospy.logwarn_throttle(5.0, f"visual_node: CameraInfo ignored ({info.width}x{info.height}, K {list(k)})")
            return
        self.info_seen = True
        try:
            tf = self.tf_buffer.lookup_transform(self.base_frame, info.header.frame_id, rospy.Time(0))
        except (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException):
            return  # counted per image until the static transform arrives
        self.projector = BevProjector(
            np.asarray(info.K).reshape(3, 3),
            transform_matrix(tf.transform),
            (info.width, info.height),
            self.config,
            ground_z=float(self.ground_z),
        )
        self.projector_key = key
        rospy.loginfo(
            "visual_node: BEV %dx%d at %.3f m from %s (%dx%d)",
            self.config.rows,
            self.config.cols,
            self.config.resolution,
            info.header.frame_id,
            info.width,
            info.height,
        )

    def on_image(self, msg: Image) -> None:
        self.counts["received"] += 1
        reason = self._check(msg)
        if reason:
            self.counts[reason] += 1
            rospy.logwarn_throttle(
                5.0, f"visual_node: image skipped ({reason}, encoding '{msg.encoding}', {msg.width}x{msg.height})"
            )
            return
        bev, valid = self.projector.project(rgb_of(msg))
        t0 = time.perf_counter()
        with torch.no_grad():
            probs = self.model.probabilities(images_to_tensor(bev[None]), self.mirror)[0].permute(1, 2, 0).numpy()
        self.infer_ms = 0.9 * self.infer_ms + 0.1 * (time.perf_counter() - t0) * 1e3
        classes = probs.argmax(axis=2).astype(np.uint8)
        classes[~valid] = INVALID
        probs = np.ascontiguousarray(probs, dtype="<f4")
        probs[~valid] = np.nan
        self.bev_pub.publish(self._image(msg.header.stamp, bev, "rgb8", 3))
        self.class_pub.publish(self._image(msg.header.stamp, classes, "mono8", 1))
        self.prob_pub.publish(self._image(msg.header.stamp, probs, "32FC3", 12))
        self.counts["published"] += 1

    def _check(self, msg: Image) -> str | None:
        if msg.encoding not in ("rgb8", "bgr8"):
            return "wrong_encoding"
        if msg.width == 0 or msg.height == 0 or not msg.data:
            return "empty_image"
        if msg.step < msg.width * 3 or len(msg.data) != msg.step * msg.height:
            return "bad_layout"
        reason, _ = self.guard.check(msg.header.stamp.to_sec())
        if reason:
            return reason
        if self.projector_key is None:
            return "no_transform" if self.info_seen else "no_camera_info"
        if (msg.width, msg.height) != (self.projector.width, self.projector.height):
            return "size_mismatch"
        return None

    def _image(self, stamp, array: np.ndarray, encoding: str, bytes_per_cell: int) -> Image:
        return image_msg(stamp, self.base_frame, array, encoding, bytes_per_cell)
