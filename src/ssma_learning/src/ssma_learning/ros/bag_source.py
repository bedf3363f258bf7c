"""Reads the proprioceptive streams of a simulator bag into ``SimArrays``.

Only ``/imu/data`` (sensor_msgs/Imu) and ``/vehicle/state`` (ssma_msgs/VehicleState)
are read, by topic name (both can be renamed). The world's seed, used to keep worlds
apart when splitting, comes from the run folder's ``sim_stats.json`` when there is one.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

from ssma_learning.bag_layout import layout_problem
from ssma_learning.datasets import SimArrays, SimSource

STATE_FIELDS = (
    "motor_torque",
    "motor_current",
    "battery_voltage",
    "motor_speed",
    "accelerator",
    "direction",
    "brake",
    "steering_angle",
    "speed",
)
WHEEL_FIELDS = ("wheel_rpm", "suspension_travel", "wheel_slip", "sinkage")


class BagReadError(RuntimeError):
    """A bag that cannot be read; the message names its path and what is wrong."""


def open_bag(path: str | pathlib.Path):
    """The rosbag.Bag at ``path`` for reading, once its record layout has been checked
    (bag_layout: a truncated, random or damaged file is refused before rosbag trusts a length
    in it). Raises BagReadError naming the path and what is wrong."""
    import rosbag  # ROS layer only

    path = pathlib.Path(path)
    if not path.is_file():
        raise BagReadError(f"{path}: no such bag")
    problem = layout_problem(path)
    if problem is not None:
        raise BagReadError(f"{path}: cannot read the bag: {problem}")
    try:
        return rosbag.Bag(str(path), "r")
    except Exception as err:  # rosbag raises many kinds for a damaged file
        raise BagReadError(f"{path}: cannot read the bag ({type(err).__name__}: {err})") from err


def read_bag_arrays(
    path: str | pathlib.Path, imu_topic: str = "/imu/data", state_topic: str = "/vehicle/state"
) -> SimArrays:
    """Arrays of the IMU and vehicle-state messages of one bag, by header stamp."""
    path = pathlib.Path(path)
    imu_t, lin, ang, ori = [], [], [], []
    st_t = []
    st = {f: [] for f in STATE_FIELDS + WHEEL_FIELDS}
    with open_bag(path) as bag:
        try:
            for topic, msg, _ in bag.read_messages(topics=[imu_topic, state_topic]):
                if topic == imu_topic:
                    imu_t.append(msg.header.stamp.to_sec())
                    a, w, q = msg.linear_acceleration, msg.angular_velocity, msg.orientation
                    lin.append((a.x, a.y, a.z))
                    ang.append((w.x, w.y, w.z))
                    ori.append((q.x, q.y, q.z, q.w))
                else:
                    st_t.append(msg.header.stamp.to_sec())
                    for f in STATE_FIELDS:
                        st[f].append(getattr(msg, f))
                    for f in WHEEL_FIELDS:
                        st[f].append(tuple(getattr(msg, f)))
        except Exception as err:  # damage inside a chunk fails in many ways; all mean the same
            raise BagReadError(f"{path}: cannot read the bag ({type(err).__name__}: {err})") from err
    if len(imu_t) < 2 or len(st_t) < 2:
        raise BagReadError(f"{path}: no {imu_topic} or {state_topic} messages")
    return SimArrays(
        t_imu=np.asarray(imu_t),
        imu={
            "linear_acceleration": np.asarray(lin),
            "angular_velocity": np.asarray(ang),
            "orientation": np.asarray(ori),
        },
        t_state=np.asarray(st_t),
        state={f: np.asarray(v, dtype=float) for f, v in st.items()},
    )


def run_seed(bag_path: pathlib.Path) -> int | None:
    """The world seed of the run a bag belongs to (its folder's sim_stats.json), if known."""
    stats = bag_path.parent / "sim_stats.json"
    try:
        return int(json.loads(stats.read_text())["seed"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def bag_source(path: str | pathlib.Path) -> SimSource:
    """A dataset source reading one bag lazily; its group is its world seed."""
    path = pathlib.Path(path)
    seed = run_seed(path)
    # collect.bag of a scenario run is named after its run folder (unique per run).
    name = path.parent.name if path.stem == "collect" and path.parent.name else path.stem
    return SimSource(
        name=name,
        load=lambda: read_bag_arrays(path),
        group=f"world{seed}" if seed is not None else name,
        seed=seed,
        path=str(path),
    )


def transform_matrix(transform) -> np.ndarray:
    """4x4 of a geometry_msgs/Transform."""
    from ssma_learning.label_projection import quaternion_matrix

    q, t = transform.rotation, transform.translation
    m = np.eye(4)
    m[:3, :3] = quaternion_matrix(q.x, q.y, q.z, q.w)
    m[:3, 3] = (t.x, t.y, t.z)
    return m


def read_camera_geometry(
    path: str | pathlib.Path, info_topic: str = "/camera/camera_info", base_frame: str = "base_link"
) -> tuple[np.ndarray, tuple[int, int], np.ndarray]:
    """K (3x3), (width, height) and the 4x4 pose of the camera's optical frame in
    ``base_frame``, from the bag's first CameraInfo and its /tf_static chain."""
    path = pathlib.Path(path)
    info, edges = None, {}
    with open_bag(path) as bag:
        try:
            for topic, msg, _ in bag.read_messages(topics=[info_topic, "/tf_static"]):
                if topic == info_topic and info is None:
                    info = msg
                elif topic == "/tf_static":
                    for tf in msg.transforms:
                        edges[tf.child_frame_id] = (tf.header.frame_id, transform_matrix(tf.transform))
                if info is not None and len(edges) >= 2 and info.header.frame_id in edges:
                    break
        except Exception as err:
            raise BagReadError(f"{path}: cannot read the bag ({type(err).__name__}: {err})") from err
    if info is None:
        raise BagReadError(f"{path}: no {info_topic}")
    T, frame = np.eye(4), info.header.frame_id
    while frame != base_frame:
        if frame not in edges:
            raise BagReadError(f"{path}: no /tf_static chain from {info.header.frame_id} to {base_frame}")
        parent, m = edges[frame]
        T, frame = m @ T, parent
    return np.asarray(info.K, float).reshape(3, 3), (int(info.width), int(info.height)), T


def read_pose_track(path: str | pathlib.Path, odom_topic: str = "/ground_truth/odom"):
    """The ground-truth track of a bag (a bev_dataset.PoseTrack, with z and orientation)."""
    from ssma_learning.bev_dataset import PoseTrack

    t, xyz, quat = [], [], []
    with open_bag(path) as bag:
        try:
            for _, msg, _ in bag.read_messages(topics=[odom_topic]):
                p, q = msg.pose.pose.position, msg.pose.pose.orientation
                t.append(msg.header.stamp.to_sec())
                xyz.append((p.x, p.y, p.z))
                quat.append((q.x, q.y, q.z, q.w))
        except Exception as err:
            raise BagReadError(f"{path}: cannot read the bag ({type(err).__name__}: {err})") from err
    xyz, q = np.asarray(xyz, float).reshape(-1, 3), np.asarray(quat, float).reshape(-1, 4)
    yaw = np.arctan2(2 * (q[:, 3] * q[:, 2] + q[:, 0] * q[:, 1]), 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2))
    return PoseTrack(np.asarray(t), xyz[:, 0], xyz[:, 1], np.unwrap(yaw), z=xyz[:, 2], quat=q)


def iter_camera_frames(path: str | pathlib.Path, image_topic: str = "/camera/image_raw"):
    """(stamp, rgb image) of every rgb8/bgr8 image in the bag, in order."""
    with open_bag(path) as bag:
        messages = bag.read_messages(topics=[image_topic])
        while True:
            try:
                _, msg, _ = next(messages)
            except StopIteration:
                return
            except Exception as err:  # damage inside a chunk; the frames before it were yielded
                raise BagReadError(f"{path}: cannot read the bag ({type(err).__name__}: {err})") from err
            if msg.encoding not in ("rgb8", "bgr8") or msg.height == 0:
                continue
            if len(msg.data) != msg.height * msg.width * 3:
                raise BagReadError(f"{path}: a {msg.width}x{msg.height} {msg.encoding} image of {len(msg.data)} bytes")
            img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3)
            yield msg.header.stamp.to_sec(), img if msg.encoding == "rgb8" else img[..., ::-1]
