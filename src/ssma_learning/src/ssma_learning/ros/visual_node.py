"""visual_node: camera image -> bird's-eye view -> MobileNetV2 mobility segmentation.

Subscribes ``camera/image_raw`` (rgb8 or bgr8) and ``camera/camera_info``; the pose of the
camera's optical frame in ``base_link`` comes from TF (a static transform, looked up once
a CameraInfo has arrived). Publishes, stamped with the source image's stamp and in frame
``base_link``:

- ``mobility/bev``          sensor_msgs/Image rgb8, the BEV image (invalid cells 0)
- ``mobility/visual``       sensor_msgs/Image mono8, class id per cell (0 low, 1 medium,
                            2 high), 255 where the cell is outside the camera's view
- ``mobility/visual_probs`` sensor_msgs/Image 32FC3, P(low), P(medium), P(high), NaN invalid
- ``diagnostics``           counts of images used and skipped (and why), 1 Hz

Faults, each counted by name on /diagnostics (SKIP_REASONS): an image in another encoding
than rgb8/bgr8 (``wrong_encoding``), without pixels (``empty_image``), whose step or data
length does not match its size (``bad_layout``), stamped more than ``~max_stamp_age`` s
behind or ``~max_stamp_lead`` s ahead of the clock (``stale_stamp``, ``future_stamp``;
``StampLimits``), of another size than the CameraInfo (``size_mismatch``), or before a
usable CameraInfo and camera transform (``no_camera_info``, ``no_transform``) is not
segmented; a CameraInfo with a zero size or non-finite or non-positive focal lengths is
ignored (``bad_camera_info``); ``time_jumped_back`` counts the clock going back (nothing here
depends on it: images of the previous timeline are then ``future_stamp``).

Grid layout (BevConfig): row 0 is the farthest row, column 0 the leftmost. map_node's
``visual/`` parameters must describe the same grid: ``x_min`` = bev/x_min,
``y_min`` = -bev/width / 2, ``resolution`` = bev/resolution, ``ground_z`` = ~ground_z;
the node also writes them under its private ``~map_geometry/`` for launch files to copy.

Parameters: ``~checkpoint`` (required, from ``ssma train-cnn``); ``~bev/x_min``,
``~bev/length``, ``~bev/width``, ``~bev/resolution`` (default: the checkpoint's grid);
``~ground_z`` (m, flat ground in base_link; default -0.17, base_link at axle height);
``~base_frame`` (default base_link); ``~mirror_average`` (default true: the probabilities are
the mean of the BEV's and of its mirror's, ``MobileNetSegmenter.probabilities``; false halves
the inference time); ``~max_stamp_age``, ``~max_stamp_lead`` (s, ``StampLimits``).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

import numpy as np
import rospy
import tf2_ros
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import CameraInfo, Image

from ssma_learning.bev import BevConfig, BevProjector
from ssma_learning.ros.bag_source import transform_matrix
from ssma_learning.seg_train import SegCheckpointError, load_segmenter
from ssma_learning.segmentation import MIRROR_AVERAGE, images_to_tensor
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


class VisualNode:
    def __init__(self):
        path = rospy.get_param("~checkpoint", "")
        if not path:
            raise ParamError(f"{rospy.resolve_name('~checkpoint')} is required (a checkpoint of ssma train-cnn)")
        self.segmenter = load_segmenter(path)  # SegCheckpointError names the path
        self.model = self.segmenter.model.eval()
        self.config = bev_config_from_params(self.segmenter.bev)
        self.ground_z = rospy.get_param("~ground_z", -0.17)
        if (
            isinstance(self.ground_z, bool)
            or not isinstance(self.ground_z, (int, float))
            or not math.isfinite(self.ground_z)
        ):
            raise ParamError(f"{rospy.resolve_name('~ground_z')} must be a finite number, got {self.ground_z!r}")
        self.base_frame = rospy.get_param("~base_frame", "base_link")
        self.mirror = rospy.get_param("~mirror_average", MIRROR_AVERAGE)
        if not isinstance(self.mirror, bool):
            raise ParamError(f"{rospy.resolve_name('~mirror_average')} must be true or false, got {self.mirror!r}")
        if abs(self.config.resolution - self.segmenter.bev.resolution) > 1e-9:
            rospy.logwarn(
                "visual_node: BEV resolution %.3f m differs from the checkpoint's %.3f m: textures are "
                "seen at another scale",
                self.config.resolution,
                self.segmenter.bev.resolution,
            )
        rospy.set_param(
            "~map_geometry",
            {
                "x_min": self.config.x_min,
                "y_min": -0.5 * self.config.cols * self.config.resolution,
                "resolution": self.config.resolution,
                "ground_z": float(self.ground_z),
            },
        )
        self._init_camera_state(stamp_limits_from_params())
        self.tf_buffer = tf2_ros.Buffer()
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.bev_pub = rospy.Publisher("mobility/bev", Image, queue_size=2)
        self.class_pub = rospy.Publisher("mobility/visual", Image, queue_size=2)
        self.prob_pub = rospy.Publisher("mobility/visual_probs", Image, queue_size=2)
        self.diag_pub = rospy.Publisher("diagnostics", DiagnosticArray, queue_size=2)
        self.info_sub = rospy.Subscriber("camera/camera_info", CameraInfo, self.on_info, queue_size=1)
        # queue_size 1: when inference falls behind, the newest frame wins over a growing backlog.
        self.image_sub = rospy.Subscriber("camera/image_raw", Image, self.on_image, queue_size=1, buff_size=2**24)
        # reset=True: a rospy timer without it dies when ROS time goes back (rosbag play --loop).
        self.diag_timer = rospy.Timer(rospy.Duration(1.0), self.publish_diagnostics, reset=True)

    def _init_camera_state(self, limits: StampLimits) -> None:
        """What the camera handling (on_info, on_image, _check) reads and counts."""
        self.projector = None
        self.projector_key = None
        self.info_seen = False
        self.counts = {"received": 0, "published": 0, **{k: 0 for k in SKIP_REASONS}}
        self.bad_camera_info = 0
        self.infer_ms = 0.0
        self.guard = StampGuard(limits, rospy.get_time)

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
        out = Image()
        out.header.stamp = stamp
        out.header.frame_id = self.base_frame
        out.height, out.width = array.shape[:2]
        out.encoding = encoding
        out.is_bigendian = 0
        out.step = out.width * bytes_per_cell
        out.data = array.tobytes()
        return out

    def publish_diagnostics(self, _event) -> None:
        skipped = sum(self.counts[k] for k in SKIP_REASONS)
        status = DiagnosticStatus(name="ssma_learning: visual_node", hardware_id="camera")
        status.level = DiagnosticStatus.OK if self.projector is not None and skipped == 0 else DiagnosticStatus.WARN
        status.message = "segmenting" if self.projector is not None else "waiting for camera_info and TF"
        status.values = [KeyValue(k, str(v)) for k, v in self.counts.items()]
        status.values += [
            KeyValue("bad_camera_info", str(self.bad_camera_info)),
            KeyValue("time_jumped_back", str(self.guard.jumps_back)),
            KeyValue("max_stamp_age", f"{self.guard.limits.max_stamp_age:g}"),
            KeyValue("max_stamp_lead", f"{self.guard.limits.max_stamp_lead:g}"),
            KeyValue("inference_ms", f"{self.infer_ms:.1f}"),
        ]
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = rospy.Time.now()
        self.diag_pub.publish(arr)


def rgb_of(msg: Image) -> np.ndarray:
    """The RGB array of an rgb8/bgr8 image that VisualNode._check accepted."""
    img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)[:, : msg.width * 3]
    img = img.reshape(msg.height, msg.width, 3)
    return np.ascontiguousarray(img[..., ::-1] if msg.encoding == "bgr8" else img)


def main() -> int:
    rospy.init_node("visual_node")
    torch.set_num_threads(1)  # one core for the CNN: the simulator and the other nodes share the machine
    try:
        VisualNode()
    except (ParamError, SegCheckpointError) as err:
        rospy.logfatal(f"visual_node: {err}")
        return 2
    rospy.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
