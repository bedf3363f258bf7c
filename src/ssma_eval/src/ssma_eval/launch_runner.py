"""A roslaunch-like command in a process group of its own, with a wall-clock limit. ROS-free."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import signal
import subprocess
import time


def descendants(pid: int) -> list[int]:
    """PIDs of every process below ``pid`` (Linux /proc), children first."""
    children: dict[int, list[int]] = {}
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue  # gone meanwhile
        # The command name may hold spaces and parentheses: the fields follow the last ')'.
        ppid = int(text.rpartition(")")[2].split()[1])
        children.setdefault(ppid, []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


@dataclasses.dataclass
class LaunchResult:
    returncode: int
    timed_out: bool
    wall_time_s: float


class LaunchRunner:
    """Runs a roslaunch-like command in its own process group, with a wall-clock limit.

    On timeout (or stop()) it sends SIGINT to the group, so that rosbag closes the bag,
    and after ``grace`` s SIGKILL to the group and to every process it started, by PID:
    roslaunch puts each node in a session of its own.
    """

    def __init__(
        self,
        command: list[str],
        env: dict[str, str],
        log_path: pathlib.Path,
        timeout: float,
        grace: float,
    ):
        self._command = command
        self._env = env
        self._log_path = log_path
        self._timeout = timeout
        self._grace = grace
        self._proc: subprocess.Popen | None = None
        self._start = 0.0

    def start(self) -> None:
        self._start = time.monotonic()
        with open(self._log_path, "wb") as log:
            self._proc = subprocess.Popen(
                self._command,
                env=self._env,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )

    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def wait(self, tick=None, poll: float = 0.5) -> LaunchResult:
        """Waits for the command to end, calling ``tick()`` every ``poll`` s."""
        timed_out = False
        while self._proc.poll() is None:
            if time.monotonic() - self._start > self._timeout:
                timed_out = True
                self.stop()
                break
            if tick is not None:
                tick()
            time.sleep(poll)
        return self.result(timed_out)

    def result(self, timed_out: bool = False) -> LaunchResult:
        """Waits for the command to end and tells how it ended."""
        return LaunchResult(self._proc.wait(), timed_out, time.monotonic() - self._start)

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def timeout(self) -> float:
        return self._timeout

    def stop(self) -> None:
        """SIGINT, then SIGKILL after the grace period, to everything the command started."""
        proc = self._proc
        if proc is None or proc.poll() is not None:
            return
        _signal_group(proc.pid, signal.SIGINT)
        try:
            proc.wait(self._grace)
            return
        except subprocess.TimeoutExpired:
            pass
        stragglers = descendants(proc.pid)
        _signal_group(proc.pid, signal.SIGKILL)
        for pid in stragglers:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait()


def _signal_group(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except ProcessLookupError:
        pass
