"""Tests of the bag summary on small bags written with the rosbag API."""

import json
import math
import pathlib
import random
import struct
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

rosbag = pytest.importorskip("rosbag")
rospy = pytest.importorskip("rospy")
nav_msgs = pytest.importorskip("nav_msgs.msg")
sensor_msgs = pytest.importorskip("sensor_msgs.msg")

from ssma_eval import cli  # noqa: E402
from ssma_eval.bag_summary import (  # noqa: E402 - after the skips above
    SummaryError,
    distance_driven,
    recover_active_bag,
    summarize_bag,
)

REPO = pathlib.Path(__file__).resolve().parents[3]
VEHICLE_YAML = REPO / "config" / "vehicle.yaml"  # motor_max_torque 11 N m
RATE = 50.0  # Hz of /vehicle/state and /ground_truth/odom


def vehicle_state_class():
    """ssma_msgs/VehicleState: the generated class, else one built from the repository's
    .msg the way rosbag builds classes for bags it reads."""
    try:
        from ssma_msgs.msg import VehicleState
    except ImportError:
        pass
    else:
        return VehicleState
    genpy_dynamic = pytest.importorskip("genpy.dynamic")
    std_msgs = pytest.importorskip("std_msgs.msg")
    text = (REPO / "src" / "ssma_msgs" / "msg" / "VehicleState.msg").read_text()
    full = f"{text}\n{'=' * 80}\nMSG: std_msgs/Header\n{std_msgs.Header._full_text}"
    try:
        return genpy_dynamic.generate_dynamic("ssma_msgs/VehicleState", full)["ssma_msgs/VehicleState"]
    except Exception as error:  # noqa: BLE001 - any failure means: no message class
        pytest.skip(f"ssma_msgs cannot be imported or built: {error}")


# The run: (duration s, speed m/s, accelerator, motor torque N m, wheel slip).
SEGMENTS = [
    (10.0, 1.5, 0.5, 3.0, 0.02),  # drives 15 m
    (3.0, 0.0, 1.0, 10.8, 0.8),  # stuck in mud: full torque, wheels spin: traction
    (4.0, 1.0, 0.5, 3.0, 0.02),  # drives 4 m
    (2.0, 0.02, 1.0, 10.5, 0.0),  # stalls on a slope: torque
    (2.0, 1.0, 0.5, 3.0, 0.02),  # drives 2 m
    (1.5, 0.0, 0.8, 5.0, 0.1),  # against a tree: other
    (0.6, 0.0, 1.0, 10.5, 0.0),  # too short to count
    (2.0, 1.0, 0.5, 3.0, 0.02),  # drives 2 m, then is reset 30 m away
    (5.0, 1.0, 0.5, 3.0, 0.02),  # drives 5 m
]
T0 = 100.0  # s, sim time of the first sample
CAMERA_FRAMES = 301  # 10 Hz over the 30.1 s run


def write_run(path, vehicle_state, t0=T0):
    with rosbag.Bag(str(path), "w") as bag:
        x, t, k = 0.0, t0, 0
        for index, (duration, speed, accelerator, torque, slip) in enumerate(SEGMENTS):
            if index == 8:
                x += 30.0  # /sim/reset_vehicle: a jump, not driving
            for _ in range(round(duration * RATE)):
                stamp = rospy.Time.from_sec(t)
                state = vehicle_state()
                state.header.stamp = stamp
                state.accelerator = accelerator
                state.speed = speed
                state.motor_torque = torque
                state.wheel_slip = [slip] * 4
                odom = nav_msgs.Odometry()
                odom.header.stamp = stamp
                odom.pose.pose.position.x = x
                odom.pose.pose.position.y = 0.5 * x  # the distance is along a slant
                odom.pose.pose.orientation.w = 1.0
                bag.write("/vehicle/state", state, stamp)
                bag.write("/ground_truth/odom", odom, stamp)
                if k % 5 == 0:
                    image = sensor_msgs.Image(height=2, width=2, encoding="mono8", step=2)
                    image.header.stamp = stamp
                    image.data = bytes(4)
                    bag.write("/camera/image_raw", image, stamp)
                x += speed / RATE
                t += 1.0 / RATE
                k += 1


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("run") / "collect.bag"
    write_run(path, vehicle_state_class())
    return path


# The step after the last sample is never seen, and the one before the jump goes with it.
DRIVEN = (15.0 + 4.0 + 2.0 * 0.02 + 2.0 + 2.0 + 5.0 - 2 * 1.0 / RATE) * math.hypot(1.0, 0.5)


def test_summary_of_a_run(run_bag, tmp_path):
    stats = tmp_path / "sim_stats.json"
    stats.write_text(json.dumps({"real_time_factor": 3.5, "sim_time_s": 30.1}))
    sim = summarize_bag(run_bag, VEHICLE_YAML, stats)["sim"]
    assert sim["real_time_factor"] == 3.5
    # The last sample is at 30.1 s - 1/50 s; the 30 m reset jump does not count.
    assert sim["duration_s"] == pytest.approx(30.08, abs=1e-3)
    assert sim["distance_m"] == pytest.approx(DRIVEN, abs=1e-3)
    assert sim["nogo_events"] == {"traction": 1, "torque": 1}
    assert sim["stuck_other"] == 1
    assert sim["camera_frames"] == CAMERA_FRAMES
    assert set(sim) == {
        "real_time_factor",
        "distance_m",
        "duration_s",
        "nogo_events",
        "stuck_other",
        "camera_frames",
    }


def test_without_stats_the_real_time_factor_is_unknown(run_bag):
    assert summarize_bag(run_bag, VEHICLE_YAML)["sim"]["real_time_factor"] is None


def test_a_weaker_motor_turns_the_slope_stall_into_a_torque_event(run_bag, tmp_path):
    # With a 12.5 N m motor the 10.5 N m stall is below 85 %: a stall of cause other.
    vehicle = tmp_path / "vehicle.yaml"
    vehicle.write_text("motor_max_torque: 12.5\n")
    sim = summarize_bag(run_bag, vehicle)["sim"]
    assert sim["nogo_events"] == {"traction": 1, "torque": 0}
    assert sim["stuck_other"] == 2


def test_cli_prints_and_writes_the_summary(run_bag, tmp_path, capsys):
    out = tmp_path / "out" / "summary.json"
    code = cli.main(
        [
            "summary",
            str(run_bag),
            "--vehicle-config",
            str(VEHICLE_YAML),
            "--json",
            str(out),
        ]
    )
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads(out.read_text())
    assert printed["sim"]["nogo_events"] == {"traction": 1, "torque": 1}


def test_corrupt_bag_names_the_path(tmp_path, capsys):
    bad = tmp_path / "corrupt.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 20)
    with pytest.raises(SummaryError, match=str(bad)):
        summarize_bag(bad, VEHICLE_YAML)
    assert cli.main(["summary", str(bad), "--vehicle-config", str(VEHICLE_YAML)]) == 1
    assert str(bad) in capsys.readouterr().err


def test_damaged_bags_are_refused_with_path_and_reason(run_bag, tmp_path, capsys):
    data = run_bag.read_bytes()
    # The first chunk follows the magic (13 bytes) and the bag header record.
    (header_len,) = struct.unpack_from("<I", data, 13)
    (padding_len,) = struct.unpack_from("<I", data, 17 + header_len)
    first_chunk = 21 + header_len + padding_len
    bad = {
        "empty.bag": (b"", "the file is empty"),
        "noise.bag": (random.Random(16).randbytes(50_000), "not a ROS bag"),
        "half.bag": (data[: len(data) // 2], "truncated"),
        "end_cut.bag": (data[:-10], "truncated"),
        # a chunk that claims a 2 GB header: refused before rosbag reads (allocates) it
        "huge_chunk.bag": (
            data[:first_chunk] + struct.pack("<I", 0x7FFFFFF0) + data[first_chunk + 4 :],
            "claims 2147483632 bytes of header",
        ),
    }
    for name, (content, reason) in bad.items():
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(SummaryError) as caught:
            summarize_bag(path, VEHICLE_YAML)
        assert str(caught.value).startswith(f"cannot read bag {path}: "), caught.value
        assert reason in str(caught.value), caught.value
    assert cli.main(["summary", str(tmp_path / "half.bag"), "--vehicle-config", str(VEHICLE_YAML)]) == 1
    assert f"cannot read bag {tmp_path / 'half.bag'}: truncated" in capsys.readouterr().err


def test_missing_bag_and_topics_name_the_path(tmp_path):
    with pytest.raises(SummaryError, match="no bag at .*nothing.bag"):
        summarize_bag(tmp_path / "nothing.bag", VEHICLE_YAML)
    empty = tmp_path / "empty.bag"
    with rosbag.Bag(str(empty), "w"):
        pass
    with pytest.raises(SummaryError, match=f"{empty} has no /vehicle/state"):
        summarize_bag(empty, VEHICLE_YAML)


def test_bad_vehicle_config(run_bag, tmp_path):
    vehicle = tmp_path / "vehicle.yaml"
    vehicle.write_text("motor_max_torque: strong\n")
    with pytest.raises(SummaryError, match="motor_max_torque"):
        summarize_bag(run_bag, vehicle)


def test_recording_cut_short_is_reindexed(tmp_path):
    active = tmp_path / "collect.bag.active"
    write_run(active, vehicle_state_class())
    # What rosbag record leaves when killed: the messages without the index.
    data = active.read_bytes()
    with rosbag.Bag(str(active)) as bag:
        index_pos = bag._index_data_pos
    active.write_bytes(data[:index_pos])
    with pytest.raises(SummaryError, match="not indexed"):
        summarize_bag(active, VEHICLE_YAML)
    bag = recover_active_bag(active)
    assert bag == tmp_path / "collect.bag" and not active.exists()
    sim = summarize_bag(bag, VEHICLE_YAML)["sim"]
    assert sim["nogo_events"] == {"traction": 1, "torque": 1}
    assert sim["camera_frames"] == CAMERA_FRAMES


def test_distance_skips_reset_jumps():
    import numpy as np

    t = np.array([0.0, 0.1, 0.2, 0.3, 0.3])
    xy = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 0.0], [5.1, 0.0], [5.11, 0.0]])
    assert distance_driven(t, xy, teleport_speed=10.0) == pytest.approx(0.21)
