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

Grid layout (BevConfig): row 0 is the farthest row, column 0 the leftmost. The grid's
geometry goes out beside the images, latched, on ``mobility/visual_geometry``
(nav_msgs/MapMetaData: resolution, columns x rows, origin.position = (``x_min`` = bev/x_min,
``y_min`` = -bev/width / 2, ``ground_z`` = ~ground_z) in base_frame), which map_node places
the probabilities with.

Parameters: ``~checkpoint`` (required, from ``ssma train-cnn``); ``~bev/x_min``,
``~bev/length``, ``~bev/width``, ``~bev/resolution`` (default: the checkpoint's grid);
``~ground_z`` (m, flat ground in base_link; default minus config/vehicle.yaml's wheel_radius:
base_link is at axle height);
``~base_frame`` (default base_link); ``~mirror_average`` (default true: the probabilities are
the mean of the BEV's and of its mirror's, ``MobileNetSegmenter.probabilities``; false halves
the inference time); ``~max_stamp_age``, ``~max_stamp_lead`` (s, ``StampLimits``);
``~image_queue`` (default 1: the newest image only; more: every image of a simulator in
lockstep is segmented, in order: ssma navigate's aware arm).

The camera handling is ``camera.CameraSegmenter``'s (ssl_node's too).
"""

from __future__ import annotations

import math
import sys

import rospy
import tf2_ros
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from ssma_learning.ros.nodes.camera import (
    SKIP_REASONS,
    CameraSegmenter,
    ParamError,
    bev_config_from_params,
    stamp_limits_from_params,
)
from ssma_learning.seg_train import SegCheckpointError, load_segmenter
from ssma_learning.segmentation import MIRROR_AVERAGE
from ssma_learning.vehicle import VEHICLE


class VisualNode(CameraSegmenter):
    """A CameraSegmenter whose model is the segmenter of ``~checkpoint``."""

    def __init__(self):
        path = rospy.get_param("~checkpoint", "")
        if not path:
            raise ParamError(f"{rospy.resolve_name('~checkpoint')} is required (a checkpoint of ssma train-cnn)")
        self.segmenter = load_segmenter(path)  # SegCheckpointError names the path
        self.model = self.segmenter.model.eval()
        config = bev_config_from_params(self.segmenter.bev)
        ground_z = rospy.get_param("~ground_z", VEHICLE.ground_z)
        if isinstance(ground_z, bool) or not isinstance(ground_z, (int, float)) or not math.isfinite(ground_z):
            raise ParamError(f"{rospy.resolve_name('~ground_z')} must be a finite number, got {ground_z!r}")
        base_frame = rospy.get_param("~base_frame", "base_link")
        mirror = rospy.get_param("~mirror_average", MIRROR_AVERAGE)
        if not isinstance(mirror, bool):
            raise ParamError(f"{rospy.resolve_name('~mirror_average')} must be true or false, got {mirror!r}")
        if abs(config.resolution - self.segmenter.bev.resolution) > 1e-9:
            rospy.logwarn(
                "visual_node: BEV resolution %.3f m differs from the checkpoint's %.3f m: textures are "
                "seen at another scale",
                config.resolution,
                self.segmenter.bev.resolution,
            )
        queue = rospy.get_param("~image_queue", 1)
        if isinstance(queue, bool) or not isinstance(queue, int) or not 1 <= queue <= 1000:
            raise ParamError(f"{rospy.resolve_name('~image_queue')} must be an integer in 1..1000, got {queue!r}")
        super().__init__(config, ground_z, base_frame, mirror, stamp_limits_from_params(), tf2_ros.Buffer())
        self._subscribe_camera(queue)
        # reset=True: a rospy timer without it dies when ROS time goes back (rosbag play --loop).
        self.diag_timer = rospy.Timer(rospy.Duration(1.0), self.publish_diagnostics, reset=True)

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
