"""Bag files: a truncated, random or damaged bag is refused with its path and what is wrong,
before rosbag believes a length or position in it (bag_layout, bag_source.open_bag)."""

import pathlib
import random
import struct
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

rosbag = pytest.importorskip("rosbag")
rospy = pytest.importorskip("rospy")
sensor_msgs = pytest.importorskip("sensor_msgs.msg")
ssma_msgs = pytest.importorskip("ssma_msgs.msg")

from ssma_learning.bag_layout import layout_problem  # noqa: E402 - after the skips above
from ssma_learning.ros.bag_source import BagReadError, read_bag_arrays, read_pose_track  # noqa: E402

RATE, SECONDS = 50.0, 4.0


def write_drive(path, compression="none"):
    """IMU and vehicle state at 50 Hz for 4 s (speed = 0.1 * sample), in many small chunks."""
    with rosbag.Bag(str(path), "w", compression=compression, chunk_threshold=2048) as bag:
        for k in range(round(RATE * SECONDS)):
            stamp = rospy.Time.from_sec(10.0 + k / RATE)
            imu = sensor_msgs.Imu()
            imu.header.stamp = stamp
            imu.linear_acceleration.z = 9.81
            imu.orientation.w = 1.0
            state = ssma_msgs.VehicleState()
            state.header.stamp = stamp
            state.speed = 0.1 * k
            bag.write("/imu/data", imu, stamp)
            bag.write("/vehicle/state", state, stamp)
    return path


def records(data: bytes):
    """(offset, header fields as {name: (value offset, value)}, data offset, data length) of
    each top-level record of a well-formed bag."""
    out, at = [], 13
    while at < len(data):
        (hlen,) = struct.unpack_from("<I", data, at)
        fields, i = {}, at + 4
        while i < at + 4 + hlen:
            (n,) = struct.unpack_from("<I", data, i)
            name, value = data[i + 4 : i + 4 + n].split(b"=", 1)
            fields[name] = (i + 4 + len(name) + 1, value)
            i += 4 + n
        (dlen,) = struct.unpack_from("<I", data, i)
        out.append((at, fields, i + 4, dlen))
        at = i + 4 + dlen
    return out


def op_records(data, op):
    return [r for r in records(data) if r[1][b"op"][1] == bytes([op])]


def patched(data: bytes, offset: int, value: bytes) -> bytes:
    return data[:offset] + value + data[offset + len(value) :]


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    return write_drive(tmp_path_factory.mktemp("bags") / "drive.bag")


def test_whole_bags_pass_and_read_as_before(drive, tmp_path):
    assert layout_problem(drive) is None
    arrays = read_bag_arrays(drive)
    n = round(RATE * SECONDS)
    assert len(arrays.t_imu) == len(arrays.t_state) == n
    np.testing.assert_allclose(arrays.state["speed"], 0.1 * np.arange(n), rtol=1e-6)
    assert layout_problem(write_drive(tmp_path / "lz4.bag", "lz4")) is None  # estimates bags are lz4
    assert layout_problem(write_drive(tmp_path / "bz2.bag", "bz2")) is None
    empty = tmp_path / "no_messages.bag"
    with rosbag.Bag(str(empty), "w"):
        pass
    assert layout_problem(empty) is None
    with pytest.raises(BagReadError, match="no /imu/data"):
        read_bag_arrays(empty)


def test_every_truncation_is_refused(drive, tmp_path):
    data = drive.read_bytes()
    boundaries = {r[0] for r in records(data)} | {r[2] for r in records(data)}
    cuts = sorted(boundaries | set(random.Random(16).sample(range(1, len(data)), 400)) - {len(data)})
    cut = tmp_path / "cut.bag"
    for n in cuts:
        cut.write_bytes(data[:n])
        problem = layout_problem(cut)
        assert problem is not None, f"a bag cut at byte {n} of {len(data)} passed"
        assert "truncated" in problem or n < 13, problem
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagReadError, match=rf"^{cut}: cannot read the bag: truncated"):
        read_bag_arrays(cut)


def test_random_and_empty_files_are_refused(tmp_path):
    rng = random.Random(16)
    path = tmp_path / "noise.bag"
    for size in (1, 12, 13, 100, 5000, 100_000):
        path.write_bytes(rng.randbytes(size))
        assert layout_problem(path).startswith("not a ROS bag: it does not begin with '#ROSBAG V2.0'")
        # The magic followed by noise: some length or field in it is wrong, and is named.
        path.write_bytes(b"#ROSBAG V2.0\n" + rng.randbytes(size))
        assert layout_problem(path) is not None
    path.write_bytes(rng.randbytes(5000))
    with pytest.raises(BagReadError, match=f"^{path}: cannot read the bag: not a ROS bag"):
        read_pose_track(path)
    path.write_bytes(b"")
    with pytest.raises(BagReadError, match=f"^{path}: cannot read the bag: the file is empty"):
        read_bag_arrays(path)
    path.write_bytes(b"#ROSBAG V1.2\n" + bytes(100))
    assert "'1.2' is not the 2.0" in layout_problem(path)
    with pytest.raises(BagReadError, match="no such bag"):
        read_bag_arrays(tmp_path / "nowhere.bag")


def lying_bags(data: bytes):
    """(name, bag bytes, what the refusal must say): headers that claim what is not there."""
    header = records(data)[0]
    chunk = op_records(data, 5)[0]
    index = op_records(data, 4)[0]
    info = op_records(data, 6)[0]
    u32, u64 = (lambda v: struct.pack("<I", v)), (lambda v: struct.pack("<Q", v))
    return [
        ("index_far", patched(data, header[1][b"index_pos"][0], u64(1 << 62)), "its index should be at byte 4611"),
        ("chunk_data_4gb", patched(data, chunk[2] - 4, u32(0xFFFFFFF0)), "claims 4294967280 bytes of data"),
        ("chunk_header_2gb", patched(data, chunk[0], u32(0x7FFFFFFF)), "claims 2147483647 bytes of header"),
        ("chunk_size_lie", patched(data, chunk[1][b"size"][0], u32(1 << 30)), "its header says"),
        ("conn_count", patched(data, header[1][b"conn_count"][0], u32(10**9)), "its header counts 1000000000 and"),
        ("chunk_count", patched(data, header[1][b"chunk_count"][0], u32(10**9)), "its header counts 2 and 1000000000"),
        ("index_count", patched(data, index[1][b"count"][0], u32(1 << 31)), "bytes for 2147483648 entries"),
        ("info_count", patched(data, info[1][b"count"][0], u32(1 << 31)), "bytes for 2147483648 connections"),
        ("info_chunk_pos", patched(data, info[1][b"chunk_pos"][0], u64(5000)), "at byte 5000 for a chunk"),
        ("field_len", patched(data, chunk[0] + 4, u32(1 << 20)), "malformed header field"),
    ]


def test_lengths_and_positions_are_checked_before_rosbag_reads(drive, tmp_path, monkeypatch):
    def no_rosbag(*args, **kwargs):
        raise AssertionError("rosbag was given a bag the layout check should have refused")

    monkeypatch.setattr(rosbag, "Bag", no_rosbag)
    for name, data, reason in lying_bags(drive.read_bytes()):
        path = tmp_path / f"{name}.bag"
        path.write_bytes(data)
        with pytest.raises(BagReadError) as caught:
            read_bag_arrays(path)
        message = str(caught.value)
        assert message.startswith(f"{path}: cannot read the bag: "), message
        assert reason in message, f"{name}: {message}"
