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
  slips; vo_run reads it for ``--scale wheel|both`` and to propagate lost frames).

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


def write_text_atomic(path: pathlib.Path, text: str | bytes, sync: bool = True) -> None:
    """``path`` holds the old contents or ``text``, never a part: a temporary beside it (fsynced
    unless ``sync`` is False), then os.replace, atomic within a directory."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(text.encode() if isinstance(text, str) else text)
        if sync:
            f.flush()
            os.fsync(f.fileno())
    os.replace(tmp, path)


def interpolate_poses(t_src, xyz, quat_xyzw, t) -> tuple[np.ndarray, np.ndarray]:
    """(inside, poses): the mask of the stamps ``t`` within the samples' span and the 4x4 poses at
    those stamps, position linear and rotation slerp between the two samples around each. The
    samples need not be sorted; of samples with the same stamp the first is used."""
    from scipy.spatial.transform import Rotation, Slerp

    t_src, xyz, quat = np.asarray(t_src, float), np.asarray(xyz, float), np.asarray(quat_xyzw, float)
    t = np.asarray(t, float)
    order = np.argsort(t_src, kind="stable")
    t_src, first = np.unique(t_src[order], return_index=True)
    xyz, quat = xyz[order][first], quat[order][first]
    if len(t_src) < 2:
        return np.zeros(len(t), bool), np.zeros((0, 4, 4))
    inside = (t >= t_src[0]) & (t <= t_src[-1])
    tq = t[inside]
    poses = np.tile(np.eye(4), (len(tq), 1, 1))
    poses[:, :3, 3] = np.column_stack([np.interp(tq, t_src, xyz[:, k]) for k in range(3)])
    if len(tq):
        poses[:, :3, :3] = Slerp(t_src, Rotation.from_quat(quat))(tq).as_matrix()
    return inside, poses


def _w_positive(q: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) signed so that w >= 0 (q and -q are the same rotation)."""
    return q * np.where(q[..., 3:] < 0, -1.0, 1.0)


def tum_text(stamps, poses) -> str:
    """TUM lines ``t x y z qx qy qz qw`` of 4x4 ``poses``."""
    from scipy.spatial.transform import Rotation

    poses = np.asarray(poses, float).reshape(-1, 4, 4)
    if not len(poses):
        return ""
    q = _w_positive(Rotation.from_matrix(poses[:, :3, :3]).as_quat())
    rows = np.column_stack((np.asarray(stamps, float), poses[:, :3, 3], q))
    return "".join(" ".join(f"{v:.9f}" for v in row) + "\n" for row in rows)


def calib_text(K: np.ndarray) -> str:
    """KITTI calib.txt: P0..P3, all the projection of the one camera (no baseline)."""
    p = np.zeros((3, 4))
    p[:, :3] = K
    numbers = " ".join(f"{v:.12e}" for v in p.ravel())
    return "".join(f"P{i}: {numbers}\n" for i in range(4))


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


def jump_indices(t, xyz, max_speed: float) -> np.ndarray:
    """Indices of the poses reached from the one before faster than ``max_speed`` (m/s): vehicle
    resets. 5 cm of slack keeps a pose stamped at the same time as the one before."""
    t, xyz = np.asarray(t, float), np.asarray(xyz, float).reshape(len(t), -1)
    steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    return np.flatnonzero(steps > max_speed * np.diff(t) + 0.05) + 1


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


def _write_frames(bag, bag_path, folders, window, config: ExportConfig) -> tuple[list, list, list]:
    """Writes the frames recorded in [lo, hi) as PNGs into ``folders`` (grey, colour or None);
    returns their stamps, the odometry rows (t, x, y, z, qx, qy, qz, qw) and the wheel rows
    (t, mean wheel rpm) within the margin."""
    import cv2
    import rospy

    (lo, hi, expected), margin = window, config.odom_margin_s
    span = {"start_time": rospy.Time.from_sec(max(lo - margin, bag.get_start_time()))}
    if math.isfinite(hi):
        span["end_time"] = rospy.Time.from_sec(hi + margin)
    stamps, odom, wheels = [], [], []
    progress = _Progress(expected, f"vo-export {bag_path.name}")
    topics = [config.image_topic, config.odom_topic, config.state_topic]
    try:
        for topic, msg, recorded in _messages(bag, bag_path, topics=topics, **span):
            if topic == config.state_topic:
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
                for folder, img in zip(folders, images):
                    if folder is not None:  # not fsynced: times.txt, written last, marks a whole export
                        write_text_atomic(folder / f"{len(stamps):06d}.png", cv2.imencode(".png", img)[1], sync=False)
                stamps.append(msg.header.stamp.to_sec())
                progress.update()
    finally:
        progress.close()
    return stamps, odom, wheels


def wheel_speed_text(t: np.ndarray, wheels: list, wheel_radius: float) -> str:
    """``stamp speed`` a line: the wheels' mean speed (m/s, signed; wheel odometry, which slips)
    at each frame stamp, interpolated between the /vehicle/state samples around it."""
    w = np.asarray(wheels, float).reshape(-1, 2)
    if len(w) < 2:
        return ""
    speed = np.interp(t, w[:, 0], w[:, 1]) * 2.0 * math.pi / 60.0 * wheel_radius
    inside = (t >= w[0, 0]) & (t <= w[-1, 0])
    return "".join(f"{s:.9f} {v:.6f}\n" for s, v in zip(t[inside], speed[inside]))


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
        stamps, odom, wheels = _write_frames(bag, bag_path, folders, (lo, hi, min(expected, count)), config)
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
