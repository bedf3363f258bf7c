"""The same world collected alone and under load gives the same bag, and loses nothing.

Real runs of ``ssma collect`` (sim_node with its camera, the driver, strict lockstep): a
30 s drive of one seed (with a reset of the vehicle), first alone, then while another camera world is collected beside it
and two processes keep both cores busy. Every topic's messages must be the same, byte for
byte with their stamps (``ssma bag-hash``), and every message the simulator counted must be
in its bag.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import shutil
import subprocess
import sys
import threading

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]
SIM_NODE = REPO / "devel" / "lib" / "ssma_sim" / "sim_node"

pytestmark = pytest.mark.skipif(
    not SIM_NODE.is_file() or shutil.which("roslaunch") is None, reason="sim_node not built"
)

#: seed 3 gives the driver up and resets the vehicle at 21.7 s: the reset must land on the same tick
SEED, DURATION = 3, 30.0


def _collect(seed: int, run_dir: pathlib.Path) -> dict:
    """One ``ssma collect`` in a process of its own (rospy allows one node per process)."""
    run_dir.mkdir(parents=True)
    script = (
        "import json, pathlib, sys\n"
        "from ssma_eval.scenario import ScenarioConfig, collect_run\n"
        "cfg = ScenarioConfig(seed=int(sys.argv[1]), duration=float(sys.argv[2]), snapshots=False)\n"
        "code, summary = collect_run(cfg, pathlib.Path(sys.argv[3]), show_progress=False, quiet=True)\n"
        "sys.exit(code)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script, str(seed), str(DURATION), str(run_dir)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return json.loads((run_dir / "summary.json").read_text())


def test_a_world_collected_alone_and_under_load_gives_the_same_bag(tmp_path):
    pytest.importorskip("rosbag")
    from ssma_eval.bag_hash import differences, hash_bag

    alone = _collect(SEED, tmp_path / "alone")

    burners = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)
    ]  # both cores busy the whole time
    try:
        other = {}
        beside = threading.Thread(target=lambda: other.update(_collect(SEED + 1, tmp_path / "beside")))
        beside.start()
        loaded = _collect(SEED, tmp_path / "loaded")
        beside.join()
    finally:
        for p in burners:
            p.kill()
            p.wait()

    for summary in (alone, loaded):
        collection = summary["collection"]
        assert collection["lost_messages"] == 0, collection
        assert collection["reproducible"] is True, summary["sim_stats"]["lockstep"]
        assert summary["sim"]["camera_frames"] == int(DURATION * 10)
        assert summary["sim_stats"]["resets"] >= 1 and summary["sim_stats"]["lockstep"]["late_resets"] == 0
    # The load was real: the loaded run ran slower, and the other world's drive is another.
    assert loaded["sim_stats"]["real_time_factor"] < alone["sim_stats"]["real_time_factor"]
    assert other["collection"]["bag_sha256"] != alone["collection"]["bag_sha256"]

    a = hash_bag(tmp_path / "alone" / "collect.bag")
    b = hash_bag(tmp_path / "loaded" / "collect.bag")
    assert differences(a, b) == []
    assert alone["collection"]["bag_sha256"] == loaded["collection"]["bag_sha256"]
    # Every topic the simulator publishes is in it, the driver's commands too: the ready
    # message and one a tick, each written when it acts (a period after its stamp).
    published = alone["sim_stats"]["published"]
    assert {"/camera/image_raw", "/imu/data", "/vehicle/state", "/ground_truth/odom", "/tf", "/cmd_drive"} <= set(a)
    assert a["/cmd_drive"].count == published["/cmd_drive"] == int(round(DURATION / 0.05))
    assert a["/imu/data"].count == published["/imu/data"]


def test_bag_hash_tells_a_changed_message_and_a_missing_one(tmp_path):
    rosbag = pytest.importorskip("rosbag")
    import rospy
    from sensor_msgs.msg import Imu

    from ssma_eval.bag_hash import differences, hash_bag, lost_messages

    def write(path, values):
        with rosbag.Bag(str(path), "w") as bag:
            for i, v in enumerate(values):
                m = Imu()
                m.header.stamp = rospy.Time.from_sec(1.0 + 0.01 * i)
                m.linear_acceleration.z = v
                bag.write("/imu/data", m, rospy.Time.from_sec(5.0 + i))  # receive times differ

    write(tmp_path / "a.bag", [9.81, 9.80, 9.82])
    write(tmp_path / "b.bag", [9.81, 9.80, 9.82])
    write(tmp_path / "c.bag", [9.81, 9.80, 9.83])
    write(tmp_path / "d.bag", [9.81, 9.80])
    a, b, c, d = (hash_bag(tmp_path / f"{n}.bag") for n in "abcd")
    assert differences(a, b) == []
    assert differences(a, c) == ["/imu/data: same count (3), different content"]
    assert differences(a, d) == ["/imu/data: 3 vs 2 messages"]
    assert lost_messages({"/imu/data": 3, "/gps/fix": 1}, {"/imu/data": 2}) == {"/imu/data": 1, "/gps/fix": 1}
    assert dataclasses.asdict(a["/imu/data"])["count"] == 3
