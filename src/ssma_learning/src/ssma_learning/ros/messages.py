"""The messages the mobility estimators publish, built the same way online and offline.

proprio_node and ``ssma map-eval``'s estimates bag (ssma_eval.estimates_bag) build their
ssma_msgs/MobilityEstimate here; visual_node, ssl_node and the estimates bag their
sensor_msgs/Image outputs and the BEV grid's geometry (``bev_geometry``, and the latched
nav_msgs/MapMetaData on ``mobility/visual_geometry`` that map_node places the images with). The message modules are imported when a message is built: the
offline commands import this module without a ROS node.
"""

from __future__ import annotations

import numpy as np


def bev_geometry(config, ground_z: float) -> dict[str, float]:
    """The BEV grid ``config`` (a BevConfig) as map_node's BevGrid places it: m per pixel, the
    near edge ``x_min`` and the right edge ``y_min`` (the grid is centred on the frame's x axis)
    and the ground's z, in the BEV's frame (base_link); map_node's ``visual/`` parameters."""
    return {
        "resolution": float(config.resolution),
        "x_min": float(config.x_min),
        "y_min": -0.5 * config.cols * config.resolution,
        "ground_z": float(ground_z),
    }


def visual_geometry_msg(config, ground_z: float, stamp=None):
    """nav_msgs/MapMetaData of a BEV grid for ``mobility/visual_geometry``: resolution, width x
    height = the images' columns x rows, origin.position = (x_min, y_min, ground_z) of
    ``bev_geometry`` (row 0 of an image is the far edge, column 0 the left: the orientation is
    identity and not used). ``stamp`` (rospy.Time) goes to map_load_time."""
    from nav_msgs.msg import MapMetaData

    g = bev_geometry(config, ground_z)
    msg = MapMetaData()
    if stamp is not None:
        msg.map_load_time = stamp
    msg.resolution = g["resolution"]
    msg.width, msg.height = int(config.cols), int(config.rows)
    msg.origin.position.x, msg.origin.position.y, msg.origin.position.z = g["x_min"], g["y_min"], g["ground_z"]
    msg.origin.orientation.w = 1.0
    return msg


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
