"""driver_node's control instants in sim time and the odometry sample that serves each
(re-exported by :mod:`ssma_sim.driver`)."""

from __future__ import annotations

import math


class ControlTicks:
    """The driver's control instants, k * ``period`` of sim time, and the odometry each is
    computed from: tick t is served by the odometry sample stamped s with s <= t < s + T
    (T the odometry's period), the newest state at t. Serving each tick from a message the
    simulator published before it reached t lets a simulator in lockstep wait at t for the
    command of t, and the command depends on nothing but the messages: the same on any load.
    Ticks are counted in integers, so that 6000 of them do not drift off the sim's steps.
    """

    def __init__(self, period: float, odom_period: float):
        if not (period > 0 and odom_period > 0):
            raise ValueError(f"periods must be > 0, got {period} and {odom_period}")
        self.period = period
        self.odom_period = odom_period
        self._next = 1  # no command at t = 0: the sim has not stepped yet
        self._last_stamp = -math.inf

    def due(self, stamp: float) -> list[float]:
        """The ticks the odometry stamped ``stamp`` serves (in order; often none)."""
        eps = 1e-9
        if stamp < self._last_stamp - eps:
            raise TimeMovedBackwards(f"odometry at {stamp:.3f} s after {self._last_stamp:.3f} s")
        self._last_stamp = stamp
        first = max(self._next, math.ceil(stamp / self.period - eps))
        ticks = []
        k = first
        while k * self.period < stamp + self.odom_period - eps:
            ticks.append(k * self.period)
            k += 1
        self._next = max(self._next, k)
        return ticks


class TimeMovedBackwards(RuntimeError):
    """Sim time went back (a bag played in a loop, a simulator restarted)."""
