"""Every server of the workspace's ROS processes listens on loopback only.

A real master (roslaunch) with a roscpp node (map_node) and a rospy node (the driver),
started in the workspace's environment (scripts/env.sh); every TCP socket they listen on
must be bound to 127.0.0.1. roscpp's XML-RPC server binds every interface by itself: this
fails without the loopback shim that env.sh preloads.
"""

from __future__ import annotations

import os
import pathlib
import signal
import socket
import subprocess
import time

import pytest

from ssma_eval.launch_runner import descendants

REPO = pathlib.Path(__file__).resolve().parents[3]
SHIM = REPO / "devel" / "lib" / "libssma_bind_loopback.so"
MAP_NODE = REPO / "devel" / "lib" / "ssma_map" / "map_node"

pytestmark = pytest.mark.skipif(not SHIM.is_file() or not MAP_NODE.is_file(), reason="workspace not built")


def _listening(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket the process listens on (IPv4 and IPv6)."""
    inodes = set()
    for fd in pathlib.Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for table, family in (("tcp", socket.AF_INET), ("tcp6", socket.AF_INET6)):
        for line in pathlib.Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] != "0A" or fields[9] not in inodes:  # 0A: LISTEN
                continue
            hex_addr, hex_port = fields[1].split(":")
            raw = bytes.fromhex(hex_addr)
            if family == socket.AF_INET:
                addr = socket.inet_ntop(family, raw[::-1])
            else:  # four little-endian 32-bit words
                addr = socket.inet_ntop(family, b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4)))
            out.append((addr, int(hex_port, 16)))
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_master_and_nodes_listen_on_loopback_only(tmp_path):
    port = _free_port()
    launch = tmp_path / "nodes.launch"
    launch.write_text(
        "<launch>\n"
        '  <node pkg="ssma_map" type="map_node" name="map"/>\n'
        '  <node pkg="rosbag" type="record" name="record" args="-O ' + str(tmp_path / "x.bag") + ' /nothing"/>\n'
        "</launch>\n"
    )
    env_cmd = f"source {REPO}/scripts/env.sh >/dev/null && exec roslaunch -p {port} {launch}"
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "ROS_IP", "ROS_HOSTNAME", "ROS_MASTER_URI")}
    env["ROS_LOG_DIR"] = str(tmp_path / "logs")
    proc = subprocess.Popen(["bash", "-c", env_cmd], env=env)
    try:
        deadline = time.monotonic() + 60.0
        names = ("rosmaster", "map_node", "record", "rosout")
        pids: dict[str, int] = {}
        while len(pids) < len(names):
            assert time.monotonic() < deadline, f"only {sorted(pids)} started"
            assert proc.poll() is None, "roslaunch ended"
            for pid in [proc.pid, *descendants(proc.pid)]:
                try:
                    argv = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
                except OSError:
                    continue
                words = [pathlib.Path(w.decode(errors="replace")).name for w in argv[:2]]
                for name in names:
                    if name in words:
                        pids[name] = pid
            time.sleep(0.5)
        # Each has its XML-RPC server up once it has registered; give them a moment.
        listening = {}
        while time.monotonic() < deadline:
            listening = {name: _listening(pid) for name, pid in pids.items()}
            if all(listening.values()) and len(listening["map_node"]) >= 2:
                break
            time.sleep(0.5)
        for name, sockets in listening.items():
            assert sockets, f"{name} listens on nothing"
            exposed = [(a, p) for a, p in sockets if a not in ("127.0.0.1", "::1")]
            assert not exposed, f"{name} listens beyond loopback: {exposed}"
    finally:
        os.kill(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            for pid in [*descendants(proc.pid), proc.pid]:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            proc.wait()
