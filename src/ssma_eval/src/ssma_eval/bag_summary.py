"""Summary of a simulated run from its rosbag: distance, duration, stuck episodes.

The ROS layer of the evaluation (it reads bags with the rosbag API); the analysis
itself is stuck.py. ``ssma summary BAG`` prints it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import pathlib
import struct
import sys

import numpy as np
import yaml

from ssma_eval.paths import repo_root
from ssma_eval.stuck import StateSamples, StuckThresholds, count_by_cause, detect_stuck
from ssma_learning.bag_layout import layout_problem

_log = logging.getLogger(__name__)


class SummaryError(RuntimeError):
    """A bag, stats file or vehicle config that cannot be read; names the path."""


@dataclasses.dataclass(frozen=True)
class SummaryConfig:
    state_topic: str = "/vehicle/state"
    odom_topic: str = "/ground_truth/odom"
    camera_topic: str = "/camera/image_raw"
    #: m/s: an odometry step faster than this is a vehicle reset, not driving
    teleport_speed: float = 10.0
    stuck: StuckThresholds = dataclasses.field(default_factory=StuckThresholds)


@dataclasses.dataclass(frozen=True)
class BagContents:
    """What the summary needs from a bag."""

    state: StateSamples
    odom_t: np.ndarray  #: s, shape (n,), sorted
    odom_xy: np.ndarray  #: m, shape (n, 2)
    camera_frames: int


def read_bag(path: os.PathLike | str, config: SummaryConfig = SummaryConfig()) -> BagContents:
    """Vehicle states, ground-truth positions and the camera frame count of a bag.

    Message times are the header stamps (sim time), or the bag's record time where a
    header has none. Raises SummaryError naming the path when the bag cannot be read.
    """
    import rosbag  # here, so that the CLI's --help works without ROS

    path = pathlib.Path(path)
    if not path.is_file():
        raise SummaryError(f"no bag at {path}")
    # Lengths and positions are checked against the file before rosbag believes them.
    problem = layout_problem(path)
    if problem is not None:
        raise SummaryError(f"cannot read bag {path}: {problem}")
    state, odom = [], []
    try:
        with rosbag.Bag(str(path), "r") as bag:
            topics = [config.state_topic, config.odom_topic]
            for topic, msg, stamp in bag.read_messages(topics=topics):
                t = msg.header.stamp.to_sec() or stamp.to_sec()
                if topic == config.state_topic:
                    state.append(
                        (
                            t,
                            msg.accelerator,
                            msg.speed,
                            msg.motor_torque,
                            *msg.wheel_slip,
                        )
                    )
                else:
                    p = msg.pose.pose.position
                    odom.append((t, p.x, p.y))
            camera_frames = bag.get_message_count(topic_filters=[config.camera_topic])
    except rosbag.ROSBagUnindexedException:
        raise SummaryError(
            f"cannot read bag {path}: it is not indexed (recording cut short?); run 'rosbag reindex {path}'"
        ) from None
    except Exception as error:  # a corrupt bag fails in many ways; all read the same
        raise SummaryError(f"cannot read bag {path}: {error}") from error
    for name, rows in ((config.state_topic, state), (config.odom_topic, odom)):
        if not rows:
            raise SummaryError(f"bag {path} has no {name} messages")
    s = np.array(state, dtype=float)
    o = np.array(odom, dtype=float)
    o = o[np.argsort(o[:, 0], kind="stable")]
    return BagContents(
        state=StateSamples.from_arrays(s[:, 0], s[:, 1], s[:, 2], s[:, 3], s[:, 4:8]),
        odom_t=o[:, 0],
        odom_xy=o[:, 1:3],
        camera_frames=int(camera_frames),
    )


def distance_driven(t: np.ndarray, xy: np.ndarray, teleport_speed: float) -> float:
    """Sum of the xy steps between positions, less the jumps of vehicle resets."""
    if len(t) < 2:
        return 0.0
    steps = np.hypot(*np.diff(xy, axis=0).T)
    # 5 cm of slack keeps a step stamped at the same time as the last one.
    driven = steps <= teleport_speed * np.diff(t) + 0.05
    return float(np.sum(steps[driven]))


def summarize(
    contents: BagContents,
    motor_max_torque: float,
    sim_stats: dict | None = None,
    config: SummaryConfig = SummaryConfig(),
) -> dict:
    """The ``{"sim": {...}}`` summary of a run."""
    episodes = detect_stuck(contents.state, motor_max_torque, config.stuck)
    counts = count_by_cause(episodes)
    times = np.concatenate((contents.state.t, contents.odom_t))
    rtf = None if sim_stats is None else sim_stats.get("real_time_factor")
    return {
        "sim": {
            "real_time_factor": rtf,
            "distance_m": round(
                distance_driven(contents.odom_t, contents.odom_xy, config.teleport_speed),
                3,
            ),
            "duration_s": round(float(times.max() - times.min()), 3),
            "nogo_events": {"traction": counts["traction"], "torque": counts["torque"]},
            "stuck_other": counts["other"],
            "camera_frames": contents.camera_frames,
        }
    }


def read_stats(path: os.PathLike | str) -> dict:
    """The simulator's stats_file (JSON object)."""
    try:
        stats = json.loads(pathlib.Path(path).read_text())
    except (OSError, ValueError) as error:
        raise SummaryError(f"cannot read sim stats {path}: {error}") from error
    if not isinstance(stats, dict):
        raise SummaryError(f"sim stats {path} is not a JSON object")
    return stats


def read_motor_max_torque(vehicle_config: os.PathLike | str) -> float:
    """motor_max_torque (N m) from a vehicle.yaml."""
    try:
        value = yaml.safe_load(pathlib.Path(vehicle_config).read_text())["motor_max_torque"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as error:
        raise SummaryError(f"cannot read motor_max_torque from {vehicle_config}: {error!r}") from error
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise SummaryError(f"{vehicle_config}: motor_max_torque must be > 0, got {value!r}")
    return float(value)


def summarize_bag(
    bag: os.PathLike | str,
    vehicle_config: os.PathLike | str,
    stats_file: os.PathLike | str | None = None,
    config: SummaryConfig = SummaryConfig(),
) -> dict:
    """Read a bag (and the sim's stats file when given) and summarize the run."""
    torque = read_motor_max_torque(vehicle_config)
    stats = read_stats(stats_file) if stats_file is not None else None
    return summarize(read_bag(bag, config), torque, stats, config)


def recover_active_bag(active: os.PathLike | str) -> pathlib.Path:
    """Turn the ``X.bag.active`` of a recording that was killed into an indexed ``X.bag``.

    As ``rosbag reindex`` does, a cut-off last chunk is dropped and the rest is kept.
    """
    import rosbag

    active = pathlib.Path(active)
    if active.suffix != ".active":
        raise ValueError(f"{active} is not a .active bag")
    final = active.with_suffix("")
    os.replace(active, final)
    try:
        bag = rosbag.Bag(str(final), "a", allow_unindexed=True)
    except Exception as error:  # a corrupt bag fails in many ways; all read the same
        raise SummaryError(f"cannot reindex {final}: {error}") from error
    try:
        for _ in bag.reindex():
            pass
    except (rosbag.ROSBagException, struct.error) as error:
        # The cut-off last chunk: what came before it is indexed by now.
        _log.warning("%s: dropped the cut-off end of the recording (%s)", final, error)
    finally:
        bag.close()
    return final


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=pathlib.Path, metavar="BAG", help="rosbag of a simulated run")
    parser.add_argument(
        "--vehicle-config",
        type=pathlib.Path,
        metavar="PATH",
        help="vehicle.yaml with motor_max_torque (default: the repository's config/)",
    )
    parser.add_argument(
        "--stats-file",
        type=pathlib.Path,
        metavar="PATH",
        help="the sim's stats JSON, for the real-time factor (default: sim_stats.json beside the bag, if there is one)",
    )
    parser.add_argument("--json", type=pathlib.Path, metavar="OUT", help="also write it here")


def run(args: argparse.Namespace) -> int:
    vehicle_config = args.vehicle_config or repo_root() / "config" / "vehicle.yaml"
    stats_file = args.stats_file
    if stats_file is None and (args.bag.parent / "sim_stats.json").is_file():
        stats_file = args.bag.parent / "sim_stats.json"
    try:
        summary = summarize_bag(args.bag, vehicle_config, stats_file)
    except SummaryError as error:
        print(f"ssma summary: {error}", file=sys.stderr)
        return 1
    text = json.dumps(summary, indent=2)
    print(text)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    return 0
