"""Input stamps against the node's clock: stale, future, out of order, and the clock going back.

ROS-free: the clock is a callable (``rospy.get_time`` in the nodes). proprio_node, visual_node
and ssl_node drop an input whose stamp fails a check, count it by reason on /diagnostics, and
start their time-dependent state afresh when the clock goes back (``rosbag play --loop``, a
restarted simulator).
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable

#: why a stamp is refused (StampGuard.check)
STAMP_REASONS = ("no_clock", "stale_stamp", "future_stamp", "out_of_order")


@dataclasses.dataclass(frozen=True)
class StampLimits:
    """How far an input's stamp may be from the node's clock when the input is handled (s of ROS time).

    The decision (issue 16). Stale: 5 s. An input that old says where the vehicle was 7.5 m
    ago at the driver's 1.5 m/s, so it has no place in a live estimate; no queue of these
    nodes holds that much under load (proprio_node's 500 IMU samples are 5 s at 100 Hz, the
    camera subscriptions keep the newest image only, ssl_node's estimates 5 s at 10 Hz), so
    only a broken or replayed stamp is that old (stamp 0, unset, is stale); and tf2's cache
    (10 s by default) still holds the transform of a 5 s old input, so a late input is
    refused for its age, not lost to a missing transform. Future: 1 s. A publisher's stamp
    runs ahead of the node's clock by the time until the node reads the next /clock
    (``rosbag play`` sends it at 100 Hz, the simulator every step: 10-100 ms of sim time on a
    loaded machine at a few times real time); ten times that is still a live input, more is
    another timeline (a bag's previous loop after the clock went back, a clock that stopped).
    ``map_node`` has the same two limits (``NodeConfig``).
    """

    max_stamp_age: float = 5.0  #: s an input's stamp may lag behind the clock
    max_stamp_lead: float = 1.0  #: s an input's stamp may run ahead of the clock

    def __post_init__(self):
        for name in ("max_stamp_age", "max_stamp_lead"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value}")


class StampGuard:
    """Checks stamps against ``clock()`` and counts the clock's jumps back; thread-safe.

    The clock is read under the guard's lock, so readings from several threads (subscriber
    callbacks, timers) are in order: only a real jump of the clock counts as one.
    """

    def __init__(self, limits: StampLimits, clock: Callable[[], float]):
        self.limits = limits
        self._clock = clock
        self._lock = threading.Lock()
        self._now: float | None = None
        self._newest: dict[str, float] = {}  # stream -> newest stamp accepted
        self.jumps_back = 0  #: times the clock went back

    def now(self) -> tuple[float, bool]:
        """The clock, and whether it went back since the previous reading (counted in
        ``jumps_back``; each stream's order starts afresh)."""
        with self._lock:
            return self._read()

    def check(self, stamp: float, stream: str | None = None) -> tuple[str | None, bool]:
        """Why an input stamped ``stamp`` is refused (one of STAMP_REASONS) or None, and whether
        the clock went back since the previous reading. With ``stream``, a stamp not after the
        newest one accepted on that stream is out of order."""
        with self._lock:
            now, jumped = self._read()
            if now <= 0.0:
                return "no_clock", jumped  # under sim time, before the first /clock
            if not stamp >= now - self.limits.max_stamp_age:
                return "stale_stamp", jumped
            if stamp > now + self.limits.max_stamp_lead:
                return "future_stamp", jumped
            if stream is not None:
                newest = self._newest.get(stream)
                if newest is not None and stamp <= newest:
                    return "out_of_order", jumped
                self._newest[stream] = stamp
            return None, jumped

    def _read(self) -> tuple[float, bool]:
        now = float(self._clock())
        jumped = self._now is not None and now < self._now
        if jumped:
            self.jumps_back += 1
            self._newest.clear()
        self._now = now
        return now, jumped
