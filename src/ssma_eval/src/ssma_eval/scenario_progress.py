"""What ``ssma collect`` shows while a run goes: the run's /clock, followed by an anonymous
rospy node in this process, against the duration (:mod:`ssma_eval.scenario`)."""

from __future__ import annotations

import os
import sys
import threading
import time


class ClockWatcher:
    """Latest /clock of the run, read by an anonymous rospy node in this process."""

    def __init__(self, env: dict[str, str]):
        self._env = env
        self._lock = threading.Lock()
        self._sim_time = 0.0
        self._started = False

    @property
    def sim_time(self) -> float:
        with self._lock:
            return self._sim_time

    def try_start(self) -> bool:
        """Starts the node once the run's master answers; False while it does not."""
        if self._started:
            return True
        import rosgraph
        import rospy
        from rosgraph_msgs.msg import Clock

        for key in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOSTNAME"):
            os.environ[key] = self._env[key]
        try:
            rosgraph.Master("/ssma_scenario", master_uri=self._env["ROS_MASTER_URI"]).getPid()
        except OSError:
            return False
        rospy.init_node("ssma_scenario", anonymous=True, disable_signals=True, disable_rosout=True)
        rospy.Subscriber("/clock", Clock, self._on_clock, queue_size=1)
        self._started = True
        return True

    def _on_clock(self, msg) -> None:
        with self._lock:
            self._sim_time = msg.clock.to_sec()

    def stop(self) -> None:
        if self._started:
            import rospy

            rospy.signal_shutdown("scenario finished")


class Progress:
    """Sim time against the duration: a tqdm bar on a terminal, a line each 10% else."""

    def __init__(self, duration: float):
        self._duration = duration
        self._wall_start = time.monotonic()
        self._next_line = 0.1
        self._bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(
                total=duration,
                unit="sim s",
                bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim s{postfix}",
            )

    def update(self, sim_time: float) -> None:
        done = min(sim_time, self._duration)
        wall = time.monotonic() - self._wall_start
        if self._bar is not None:
            self._bar.n = done
            self._bar.set_postfix_str(f"{sim_time / wall:.2f}x real time" if wall > 0 else "")
        elif done >= self._next_line * self._duration:
            print(
                f"ssma collect: {done:.0f}/{self._duration:.0f} s of sim time",
                file=sys.stderr,
            )
            while self._next_line * self._duration <= done:
                self._next_line += 0.1

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
