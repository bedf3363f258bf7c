"""The messages the mobility estimators publish, built the same way online and offline.

proprio_node and ``ssma map-eval``'s estimates bag (ssma_eval.estimates_bag) build their
ssma_msgs/MobilityEstimate here; visual_node, ssl_node and the estimates bag their
sensor_msgs/Image outputs. The message modules are imported when a message is built: the
offline commands import this module without a ROS node.
"""

from __future__ import annotations

import numpy as np


def window_middle(est) -> float:
    """s: the middle of an online Estimate's window, where its pose is looked up."""
    return 0.5 * (est.window_start + est.stamp)


def mobility_estimate_msg(est, frame_id: str):
    """ssma_msgs/MobilityEstimate of an online Estimate: header stamped with the window's end,
    in ``frame_id``; label, probabilities, window_start and window_end. Its pose (base_link in
    ``frame_id`` at ``window_middle(est)``) is the caller's to fill: the message's is zero."""
    import rospy

    from ssma_msgs.msg import MobilityEstimate

    msg = MobilityEstimate()
    msg.header.stamp = rospy.Time.from_sec(est.stamp)
    msg.header.frame_id = frame_id
    msg.label = est.label
    msg.probabilities = [float(p) for p in est.probabilities]
    msg.window_start = est.window_start
    msg.window_end = est.stamp
    return msg


def image_msg(stamp, frame_id: str, array: np.ndarray, encoding: str, bytes_per_cell: int):
    """sensor_msgs/Image of an (H, W[, C]) array whose cells are ``bytes_per_cell`` bytes."""
    from sensor_msgs.msg import Image

    out = Image()
    out.header.stamp = stamp
    out.header.frame_id = frame_id
    out.height, out.width = array.shape[:2]
    out.encoding = encoding
    out.is_bigendian = 0
    out.step = out.width * bytes_per_cell
    out.data = array.tobytes()
    return out


def probs_image_msg(stamp, frame_id: str, probs: np.ndarray):
    """sensor_msgs/Image 32FC3 of one (H, W, 3) float32 probability image."""
    return image_msg(stamp, frame_id, np.ascontiguousarray(probs, dtype="<f4"), "32FC3", 12)
