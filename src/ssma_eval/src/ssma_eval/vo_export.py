"""Camera frames of a simulator bag in the KITTI odometry layout, with their ground truth.

``ssma vo-export --bag BAG --out DIR`` writes what ``vo_run`` reads and ``ssma vo-eval``
compares against:

- ``image_0/000000.png ...``: the frames in grey (``--colour`` adds ``image_2/``: BGR);
- ``times.txt``: each frame's header stamp (s), one a line;
- ``calib.txt``: ``P0:`` to ``P3:``, the 3x4 projection ``fx 0 cx 0 0 fy cy 0 0 0 1 0``;
- ``camera.yaml``: fx, fy, cx, cy, width, height, dist and ``base_to_camera`` (the pose of
  the camera's optical frame in base_link, from /tf_static);
- ``groundtruth.txt`` / ``groundtruth_base.txt``: TUM trajectories (``t x y z qx qy qz qw``)
  of the optical frame / of base_link in odom at each frame's stamp, from /ground_truth/odom
  (position linear, rotation slerp between the two samples around the stamp). Frames outside
  the ground truth's span get no line. Vehicle resets (ground-truth steps faster than 10 m/s)
  are reported by the frame after them: no VO follows a teleport.
- ``wheel_speed.txt``: ``stamp speed`` at each frame, the wheels' mean speed from
  /vehicle/state's wheel_rpm and config/vehicle.yaml's wheel_radius (wheel odometry: it
  slips; vo_run reads it for ``--scale wheel|both`` and to propagate lost frames);
- ``imu.txt``: ``stamp wx wy wz``, /imu/data's rates in base_link (vo_run: the rotation prior).

``--start S --duration D`` export the frames recorded from S s into the bag for D s (bag time,
as ``rosbag play -s S -u D``). Text files are written whole or not at all (a temporary beside
them, then os.replace); times.txt is removed first, so a killed export has none.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import os
import pathlib
import sys
import time

import numpy as np
import yaml

from ssma_eval.bag_summary import SummaryConfig
from ssma_eval.vo_files import (  # noqa: F401 - part of this module's interface (tests, vo_eval)
    _w_positive,
    calib_text,
    imu_text,
    interpolate_poses,
    jump_indices,
    tum_text,
    wheel_speed_text,
    write_text_atomic,
)
from ssma_learning.ros.bag_source import BagReadError, open_bag, transform_matrix
from ssma_learning.vehicle import load_vehicle

_log = logging.getLogger(__name__)

#: Encodings read, and their bytes per pixel.
ENCODINGS = {"rgb8": 3, "bgr8": 3, "mono8": 1}
#: s: the window is moved this much earlier, since a bag's start is often a latched message
#: recorded a hair after the whole second the frames are stamped on (--start 10 keeps 10.0).
_EDGE_S = 1e-6


class ExportError(RuntimeError):
    """A bag that cannot be exported; the message names the bag and what is missing."""


@dataclasses.dataclass(frozen=True)
class ExportConfig:
    image_topic: str = "/camera/image_raw"
    info_topic: str = "/camera/camera_info"
    odom_topic: str = "/ground_truth/odom"
    state_topic: str = "/vehicle/state"
    imu_topic: str = "/imu/data"
    base_frame: str = "base_link"
    #: s of ground truth read either side of the exported window, so that its first and last
    #: frames have samples around them
    odom_margin_s: float = 1.0
    #: m/s: a ground-truth step faster than this is a vehicle reset (the sim's teleport)
    teleport_speed: float = SummaryConfig.teleport_speed


@dataclasses.dataclass(frozen=True)
class CameraGeometry:
    K: np.ndarray  #: 3x3
    width: int
    height: int
    dist: list  #: k1 k2 p1 p2 k3 (plumb bob)
    frame_id: str  #: the camera's optical frame
    mount: np.ndarray  #: 4x4 pose of frame_id in the base frame


@dataclasses.dataclass(frozen=True)
class ExportResult:
    out: pathlib.Path
    frames: int
    groundtruth: int  #: frames with a ground-truth pose
    skipped: int  #: frames outside the ground truth's span
    groundtruth_span: tuple[float, float] | None  #: s, first and last odometry stamp read
    resets: tuple[int, ...]  #: the first frame after each vehicle reset (a ground-truth jump)
    first_stamp: float  #: s
    last_stamp: float  #: s
    seconds: float  #: wall time of the export


def image_arrays(msg, colour: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """(grey, BGR or None) of a sensor_msgs/Image in one of ENCODINGS."""
    import cv2

    channels = ENCODINGS.get(msg.encoding)
    if channels is None:
        raise ExportError(f"unsupported image encoding {msg.encoding!r} (exported: {', '.join(ENCODINGS)})")
    row = msg.width * channels
    if msg.height == 0 or msg.step < row or len(msg.data) < msg.step * msg.height:
        size = f"{msg.width}x{msg.height} {msg.encoding} image of step {msg.step}"
        raise ExportError(f"a {size} has {len(msg.data)} bytes")
    pixels = np.frombuffer(msg.data, np.uint8, count=msg.step * msg.height).reshape(msg.height, msg.step)[:, :row]
    if channels == 1:
        grey = np.ascontiguousarray(pixels)
        return grey, cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR) if colour else None
    img = np.ascontiguousarray(pixels).reshape(msg.height, msg.width, 3)
    rgb = msg.encoding == "rgb8"
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY if rgb else cv2.COLOR_BGR2GRAY)
    if not colour:
        return grey, None
    return grey, cv2.cvtColor(img, cv2.COLOR_RGB2BGR) if rgb else img


def _messages(bag, path: pathlib.Path, **kwargs):
    """bag.read_messages, with damage inside a chunk named as an ExportError."""
    messages = bag.read_messages(**kwargs)
    while True:
        try:
            yield next(messages)
        except StopIteration:
            return
        except Exception as err:  # a damaged chunk fails in many ways; all mean the same
            raise ExportError(f"{path}: cannot read the bag ({type(err).__name__}: {err})") from err


def read_camera(bag, path: pathlib.Path, config: ExportConfig) -> CameraGeometry:
    """The intrinsics of the bag's first CameraInfo and its optical frame's pose in the base frame
    (the /tf_static chain). Reads only those topics' chunks."""
    topics = bag.get_type_and_topic_info().topics
    for topic in (config.image_topic, config.info_topic):
        if topic not in topics:
            raise ExportError(f"{path}: no {topic} in the bag (it has {', '.join(sorted(topics)) or 'no topics'})")
    if "/tf_static" not in topics:
        raise ExportError(f"{path}: no /tf_static in the bag: the camera's mount on {config.base_frame} is unknown")
    info = next((m for _, m, _ in _messages(bag, path, topics=[config.info_topic])), None)
    if info is None:
        raise ExportError(f"{path}: no {config.info_topic} messages")
    edges = {}
    for _, msg, _ in _messages(bag, path, topics=["/tf_static"]):
        for tf in msg.transforms:
            edges[tf.child_frame_id] = (tf.header.frame_id, transform_matrix(tf.transform))
    known = ", ".join(f"{p}->{c}" for c, (p, _) in sorted(edges.items()))
    mount, frame = np.eye(4), info.header.frame_id
    while frame != config.base_frame:
        if frame not in edges:
            raise ExportError(
                f"{path}: no /tf_static transform chain from {config.base_frame} to the camera's "
                f"{info.header.frame_id} (it has {known or 'none'})"
            )
        parent, m = edges.pop(frame)  # popped: a cycle in the tree ends in the error above
        mount, frame = m @ mount, parent
    K = np.asarray(info.K, float).reshape(3, 3)
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ExportError(f"{path}: {config.info_topic} has no intrinsics (K = {list(info.K)})")
    dist = [float(d) for d in info.D[:5]] + [0.0] * (5 - min(len(info.D), 5))
    if any(dist) and info.distortion_model != "plumb_bob":
        _log.warning("%s: distortion model %r written as plumb bob", path, info.distortion_model)
    return CameraGeometry(K, int(info.width), int(info.height), dist, info.header.frame_id, mount)


def camera_yaml(camera: CameraGeometry, base_frame: str) -> str:
    from scipy.spatial.transform import Rotation

    q = _w_positive(Rotation.from_matrix(camera.mount[:3, :3]).as_quat())
    names = {"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}
    doc = {name: float(camera.K[ij]) for name, ij in names.items()}
    doc.update(width=camera.width, height=camera.height, dist=camera.dist, frame_id=camera.frame_id)
    mount = {"translation": [float(v) for v in camera.mount[:3, 3]], "rotation": [float(v) for v in q]}
    doc.update(base_frame=base_frame, base_to_camera=mount)
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


class _Progress:
    """A tqdm bar when tqdm imports, else a line on stderr every 10 %."""

    def __init__(self, total: int, desc: str):
        self.total, self.desc, self.done, self.bar = max(total, 1), desc, 0, None
        try:
            from tqdm import tqdm
        except ImportError:
            return
        interval = 1.0 if sys.stderr.isatty() else 15.0  # a log file gets a line every 15 s
        self.bar = tqdm(total=total, desc=desc, unit="frame", file=sys.stderr, mininterval=interval)

    def update(self) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update()
        elif self.done * 10 // self.total > (self.done - 1) * 10 // self.total:
            print(f"{self.desc}: {self.done} frames ({100 * self.done // self.total} %)", file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _write_frames(bag, bag_path, folders, window, config: ExportConfig) -> tuple[list, list, list, list]:
    """Writes the frames recorded in [lo, hi) as PNGs into ``folders`` (grey, colour or None);
    returns their stamps, the odometry rows (t, x, y, z, qx, qy, qz, qw), the wheel rows
    (t, mean wheel rpm) and the gyro rows (t, wx, wy, wz, frame) within the margin."""
    import cv2
    import rospy

    (lo, hi, expected), margin = window, config.odom_margin_s
    span = {"start_time": rospy.Time.from_sec(max(lo - margin, bag.get_start_time()))}
    if math.isfinite(hi):
        span["end_time"] = rospy.Time.from_sec(hi + margin)
    stamps, odom, wheels, gyro = [], [], [], []
    progress = _Progress(expected, f"vo-export {bag_path.name}")
    topics = [config.image_topic, config.odom_topic, config.state_topic, config.imu_topic]
    try:
        for topic, msg, recorded in _messages(bag, bag_path, topics=topics, **span):
            if topic == config.imu_topic:
                w = msg.angular_velocity
                if all(math.isfinite(v) for v in (w.x, w.y, w.z)):
                    gyro.append((msg.header.stamp.to_sec(), w.x, w.y, w.z, msg.header.frame_id))
            elif topic == config.state_topic:
                rpm = np.asarray(msg.wheel_rpm, float)
                if rpm.size and np.all(np.isfinite(rpm)):
                    wheels.append((msg.header.stamp.to_sec(), float(rpm.mean())))
            elif topic == config.odom_topic:
                if msg.child_frame_id and msg.child_frame_id != config.base_frame:
                    what = f"the pose of {msg.child_frame_id!r}, not of {config.base_frame!r}"
                    raise ExportError(f"{bag_path}: {config.odom_topic} is {what}")
                p, q = msg.pose.pose.position, msg.pose.pose.orientation
                odom.append((msg.header.stamp.to_sec(), p.x, p.y, p.z, q.x, q.y, q.z, q.w))
            elif lo <= recorded.to_sec() < hi:
                try:
                    images = image_arrays(msg, colour=folders[1] is not None)
                except ExportError as err:
                    raise ExportError(f"{bag_path}: frame {len(stamps)} ({config.image_topic}): {err}") from None
                for folder, img in zip(folders, images, strict=True):
                    if folder is not None:  # not fsynced: times.txt, written last, marks a whole export
                        write_text_atomic(folder / f"{len(stamps):06d}.png", cv2.imencode(".png", img)[1], sync=False)
                stamps.append(msg.header.stamp.to_sec())
                progress.update()
    finally:
        progress.close()
    return stamps, odom, wheels, gyro


def _static_rotation(bag, path: pathlib.Path, base: str, frame: str) -> np.ndarray:
    """The rotation of ``frame`` in ``base`` from /tf_static (identity when ``frame`` is ``base``
    or has no chain to it: the simulator's imu_link is not rotated)."""
    edges = {}
    for _, msg, _ in _messages(bag, path, topics=["/tf_static"]):
        for tf in msg.transforms:
            edges[tf.child_frame_id] = (tf.header.frame_id, transform_matrix(tf.transform))
    R = np.eye(3)
    while frame and frame != base and frame in edges:
        parent, m = edges[frame]
        R, frame = m[:3, :3] @ R, parent
    return R if frame in ("", base) else np.eye(3)


def export_bag(
    bag_path: os.PathLike | str,
    out: os.PathLike | str,
    colour: bool = False,
    start: float = 0.0,
    duration: float | None = None,
    config: ExportConfig = ExportConfig(),
) -> ExportResult:
    """Write the KITTI layout of the module's docstring to ``out``; raises ExportError naming the
    bag and what is wrong."""
    began = time.monotonic()
    bag_path, out = pathlib.Path(bag_path), pathlib.Path(out)
    if not (start >= 0 and math.isfinite(start)) or (duration is not None and not duration > 0):
        raise ExportError(f"--start must be >= 0 and --duration > 0 (got {start}, {duration})")
    try:
        bag_ctx = open_bag(bag_path)
    except BagReadError as err:
        raise ExportError(str(err)) from None
    folders = (out / "image_0", out / "image_2" if colour else None)
    with bag_ctx as bag:
        camera = read_camera(bag, bag_path, config)
        t0, t1 = bag.get_start_time(), bag.get_end_time()
        lo = t0 + start - _EDGE_S
        hi = math.inf if duration is None else lo + duration
        count = bag.get_message_count(topic_filters=[config.image_topic])
        expected = round(count * max(min(hi, t1) - lo, 0.0) / max(t1 - t0, 1e-9))
        for folder in filter(None, folders):
            folder.mkdir(parents=True, exist_ok=True)
        (out / "times.txt").unlink(missing_ok=True)
        stamps, odom, wheels, gyro = _write_frames(bag, bag_path, folders, (lo, hi, min(expected, count)), config)
        imu_rotation = _static_rotation(bag, bag_path, config.base_frame, gyro[0][4] if gyro else "")
    if not stamps:
        window = f"from {start} s into the bag" + ("" if duration is None else f" for {duration} s")
        raise ExportError(f"{bag_path}: no {config.image_topic} frames {window}")
    for folder in filter(None, folders):
        for png in folder.glob("[0-9][0-9][0-9][0-9][0-9][0-9].png"):  # of an earlier, longer export
            if int(png.stem) >= len(stamps):
                png.unlink()
    if not colour and (out / "image_2").is_dir():
        _log.warning("%s is from an earlier export (no --colour this time)", out / "image_2")
    t = np.asarray(stamps)
    if np.any(np.diff(t) <= 0):
        _log.warning("%s: %d frames are stamped no later than the one before", bag_path, np.sum(np.diff(t) <= 0))
    odom = np.asarray(odom, float).reshape(-1, 8)
    if len(odom) < 2:
        _log.warning("%s: %d %s messages in the window: no ground truth", bag_path, len(odom), config.odom_topic)
    inside, base = interpolate_poses(odom[:, 0], odom[:, 1:4], odom[:, 4:8], t)
    if not np.all(np.isfinite(base)):
        raise ExportError(f"{bag_path}: {config.odom_topic} has non-finite poses")
    write_text_atomic(out / "groundtruth_base.txt", tum_text(t[inside], base))
    write_text_atomic(out / "groundtruth.txt", tum_text(t[inside], base @ camera.mount))
    write_text_atomic(out / "calib.txt", calib_text(camera.K))
    write_text_atomic(out / "camera.yaml", camera_yaml(camera, config.base_frame))
    write_text_atomic(out / "wheel_speed.txt", wheel_speed_text(t, wheels, load_vehicle().wheel_radius))
    write_text_atomic(out / "imu.txt", imu_text(gyro, imu_rotation))
    write_text_atomic(out / "times.txt", "".join(f"{s:.9f}\n" for s in t))
    resets = np.flatnonzero(inside)[jump_indices(t[inside], base[:, :3, 3], config.teleport_speed)]
    gt_span = (float(odom[:, 0].min()), float(odom[:, 0].max())) if len(odom) else None
    n, with_gt, seconds = len(t), int(np.sum(inside)), time.monotonic() - began
    return ExportResult(out, n, with_gt, n - with_gt, gt_span, tuple(map(int, resets)), t[0], t[-1], seconds)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", type=pathlib.Path, required=True, metavar="BAG", help="rosbag of a simulated run")
    parser.add_argument("--out", type=pathlib.Path, required=True, metavar="DIR", help="folder of the KITTI layout")
    parser.add_argument("--colour", action="store_true", help="also image_2/: the frames in colour (BGR PNG)")
    parser.add_argument("--start", type=float, default=0.0, metavar="S", help="s into the bag (default 0)")
    parser.add_argument("--duration", type=float, metavar="D", help="s of frames from --start (default: to the end)")


def run(args: argparse.Namespace) -> int:
    try:
        r = export_bag(args.bag, args.out, args.colour, args.start, args.duration)
    except ExportError as error:
        print(f"ssma vo-export: {error}", file=sys.stderr)
        return 1
    print(f"{r.frames} frames ({r.first_stamp:.3f} to {r.last_stamp:.3f} s) to {r.out} in {r.seconds:.1f} s")
    print(f"{r.groundtruth} frames with ground truth")
    if r.skipped:
        span = "none" if r.groundtruth_span is None else "{:.3f} to {:.3f} s".format(*r.groundtruth_span)
        print(f"{r.skipped} frames outside the ground truth's span ({span}) have no groundtruth line", file=sys.stderr)
    if r.resets:
        at = ", ".join(str(k) for k in r.resets)
        print(f"{len(r.resets)} vehicle resets (ground-truth jumps), before frames {at}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vo-export", description=__doc__.strip().splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
