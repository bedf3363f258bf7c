"""Shared parts of the fault rostests (*_faults_test.py): a /clock the test moves (and sends
back, as ``rosbag play --loop`` does), recorders that wait in wall time, diagnostics by key,
and SIGKILL of a node by the PID its XML-RPC API reports.

Every wait is in wall time with a generous deadline: sim time is the test's own and jumps."""

from __future__ import annotations

import ctypes
import math
import os
import signal
import subprocess
import threading
import time
import xmlrpc.client

import rosgraph
import rosnode
import rospy
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock


def start(cmd: list[str], **kwargs) -> subprocess.Popen:
    """Popen of ``cmd`` that gets SIGTERM when this test process ends, even when rostest kills it."""

    def pdeathsig():
        ctypes.CDLL("libc.so.6").prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG

    return subprocess.Popen(cmd, preexec_fn=pdeathsig, **kwargs)


def wall_wait(pred, timeout: float, step: float = 0.05):
    """``pred()``'s first truthy value within ``timeout`` s of wall time, else its last value."""
    end = time.monotonic() + timeout
    while True:
        value = pred()
        if value or time.monotonic() > end or rospy.is_shutdown():
            return value
        time.sleep(step)


class SimClock:
    """Publishes /clock at 100 Hz of wall time, sim time running at ``rate`` x real time from
    ``start``; ``jump_to`` sets it (back or ahead), ``hold`` stops it."""

    def __init__(self, start: float = 100.0, rate: float = 1.0):
        self.pub = rospy.Publisher("/clock", Clock, queue_size=10)
        self.lock = threading.Lock()
        self.rate = rate
        self.base, self.wall0 = start, time.monotonic()
        self.held = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def now(self) -> float:
        with self.lock:
            if self.held:
                return self.base
            return self.base + (time.monotonic() - self.wall0) * self.rate

    def stamp(self, offset: float = 0.0) -> rospy.Time:
        return rospy.Time.from_sec(max(self.now() + offset, 0.0))

    def jump_to(self, t: float) -> None:
        with self.lock:
            self.base, self.wall0 = t, time.monotonic()

    def _run(self) -> None:
        while not rospy.is_shutdown():
            try:
                self.pub.publish(Clock(clock=self.stamp()))
            except rospy.ROSException:
                return  # the test's node is shutting down
            time.sleep(0.01)


class Recorder:
    """Every message of a topic with its wall time of arrival."""

    def __init__(self, topic: str, msg_type, queue_size: int = 100, **kwargs):
        self.lock = threading.Lock()
        self.msgs: list[tuple[float, object]] = []
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=queue_size, **kwargs)

    def _cb(self, msg) -> None:
        with self.lock:
            self.msgs.append((time.monotonic(), msg))

    def since(self, wall: float = -1.0, until: float = math.inf) -> list:
        """The messages received in [wall, until) (wall time)."""
        with self.lock:
            return [m for t, m in self.msgs if wall <= t < until]

    def wait(self, pred, timeout: float, since: float = -1.0):
        """The newest message received after ``since`` (wall) with ``pred(msg)``, or None."""
        return wall_wait(lambda: next((m for m in reversed(self.since(since)) if pred(m)), None), timeout)


class Diagnostics(Recorder):
    """/diagnostics of one status name: the values of each as a dict."""

    def __init__(self, name: str):
        super().__init__("/diagnostics", DiagnosticArray, queue_size=200)
        self.name = name

    def all(self, since: float = -1.0, until: float = math.inf) -> list[dict]:
        return [
            {kv.key: kv.value for kv in s.values}
            for arr in self.since(since, until)
            for s in arr.status
            if s.name == self.name
        ]

    def latest(self) -> dict:
        values = self.all()
        return values[-1] if values else {}

    def wait_for(self, pred, timeout: float, since: float = -1.0) -> dict | None:
        """The newest values received after ``since`` for which ``pred(values)`` holds, or None."""

        def hit():
            return next((v for v in reversed(self.all(since)) if _safe(pred, v)), None)

        return wall_wait(hit, timeout)


def _safe(pred, values) -> bool:
    try:
        return bool(pred(values))
    except (KeyError, ValueError):
        return False


def count(values: dict, key: str) -> float:
    """A diagnostics value as a number (KeyError when absent)."""
    return float(values[key])


def node_pid(name: str) -> int | None:
    """The PID of node ``name`` from its XML-RPC getPid, or None while it is not registered."""
    try:
        uri = rosnode.get_api_uri(rosgraph.Master(rospy.get_name()), name, skip_cache=True)
        if not uri:
            return None
        code, _, pid = xmlrpc.client.ServerProxy(uri).getPid(rospy.get_name())
    except (OSError, rosnode.ROSNodeIOException, xmlrpc.client.Error):
        return None  # registered but gone (killed), or the master is busy
    return int(pid) if code == 1 else None


def kill(name: str) -> tuple[int, float]:
    """SIGKILLs node ``name`` by its PID; (pid, wall time of the kill)."""
    pid = wall_wait(lambda: node_pid(name), 30.0)
    assert pid, f"no PID for {name}"
    os.kill(pid, signal.SIGKILL)
    return pid, time.monotonic()


def respawned(name: str, old_pid: int, timeout: float) -> int | None:
    """The PID of the node that replaced ``old_pid`` under ``name`` (roslaunch's respawn)."""
    return wall_wait(lambda: (lambda p: p if p and p != old_pid else None)(node_pid(name)), timeout, step=0.2)
