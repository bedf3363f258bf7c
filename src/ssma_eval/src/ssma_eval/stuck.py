"""Stuck episodes of the vehicle, found from its own proprioceptive state. ROS-free.

An episode is a stretch where the driver presses the accelerator and the vehicle does
not move. Its cause follows the paper's No-Go conditions: the wheels spinning
(``traction``), else the motor at its torque limit (``torque``), else neither, e.g. a
tree (``other``).
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

# Sample times are sums of float periods: thresholds on durations get a little slack.
_TIME_EPS = 1e-9


class StuckCause(enum.StrEnum):
    TORQUE = "torque"
    TRACTION = "traction"
    OTHER = "other"


@dataclasses.dataclass(frozen=True)
class StuckThresholds:
    """What counts as stuck, and how its cause is told."""

    min_accelerator: float = 0.25  #: accelerator [0, 1] at or above which it is pressed
    max_speed: float = 0.1  #: m/s, |speed| below which the vehicle does not move
    min_duration: float = 1.0  #: s an episode lasts at least
    merge_gap: float = 0.5  #: s, shorter breaks between two stretches join them
    torque_fraction: float = 0.85  #: of motor_max_torque: median |torque| of a stall
    min_slip: float = 0.4  #: median of the mean |wheel slip| of a traction loss


@dataclasses.dataclass(frozen=True)
class StateSamples:
    """VehicleState samples as arrays, in time order."""

    t: np.ndarray  #: s, shape (n,)
    accelerator: np.ndarray  #: [0, 1], shape (n,)
    speed: np.ndarray  #: m/s, shape (n,)
    motor_torque: np.ndarray  #: N m, shape (n,)
    wheel_slip: np.ndarray  #: slip ratio per wheel, shape (n, 4)

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in ("accelerator", "speed", "motor_torque"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} has shape {getattr(self, name).shape}, not ({n},)")
        if self.wheel_slip.shape != (n, 4):
            raise ValueError(f"wheel_slip has shape {self.wheel_slip.shape}, not ({n}, 4)")
        if n > 1 and np.any(np.diff(self.t) < 0):
            raise ValueError("sample times decrease")

    @classmethod
    def from_arrays(cls, t, accelerator, speed, motor_torque, wheel_slip) -> StateSamples:
        """Samples from array-likes, sorted by time."""
        t = np.asarray(t, dtype=float)
        order = np.argsort(t, kind="stable")
        return cls(
            t=t[order],
            accelerator=np.asarray(accelerator, dtype=float)[order],
            speed=np.asarray(speed, dtype=float)[order],
            motor_torque=np.asarray(motor_torque, dtype=float)[order],
            wheel_slip=np.asarray(wheel_slip, dtype=float).reshape(len(t), 4)[order],
        )


@dataclasses.dataclass(frozen=True)
class StuckEpisode:
    start: float  #: s, time of the first stuck sample
    end: float  #: s, time the last stuck sample ends (the next sample's time)
    cause: StuckCause

    @property
    def duration(self) -> float:
        return self.end - self.start


def detect_stuck(
    samples: StateSamples,
    motor_max_torque: float,
    thresholds: StuckThresholds = StuckThresholds(),
) -> list[StuckEpisode]:
    """Stuck episodes in ``samples``, in time order.

    Each sample is taken to hold until the next one, the last for the median sample
    period, so 50 stuck samples at 50 Hz make a 1.0 s episode.
    """
    n = len(samples.t)
    if n == 0:
        return []
    if motor_max_torque <= 0:
        raise ValueError(f"motor_max_torque must be > 0, got {motor_max_torque}")
    th = thresholds
    stuck = (samples.accelerator >= th.min_accelerator) & (np.abs(samples.speed) < th.max_speed)
    period = float(np.median(np.diff(samples.t))) if n > 1 else 0.0
    ends = np.append(samples.t[1:], samples.t[-1] + period)

    runs = []  # [first index, last index] of each stretch of stuck samples
    edges = np.diff(np.concatenate(([0], stuck.astype(np.int8), [0])))
    for first, after in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if runs and samples.t[first] - ends[runs[-1][1]] < th.merge_gap - _TIME_EPS:
            runs[-1][1] = after - 1
        else:
            runs.append([first, after - 1])

    episodes = []
    for first, last in runs:
        start, end = float(samples.t[first]), float(ends[last])
        if end - start < th.min_duration - _TIME_EPS:
            continue
        span = slice(first, last + 1)
        episodes.append(StuckEpisode(start, end, _cause(samples, span, stuck[span], motor_max_torque, th)))
    return episodes


def _cause(
    samples: StateSamples,
    span: slice,
    stuck: np.ndarray,
    motor_max_torque: float,
    th: StuckThresholds,
) -> StuckCause:
    # The medians run over the stuck samples only: a merged gap is not part of the stall.
    # Spinning wheels come first: a motor still below its base speed gives full torque
    # into a wheel that spins, so full torque with slip is a traction loss; a torque
    # stall is full torque with the wheels held (a slope too steep to climb).
    slip = np.mean(np.abs(samples.wheel_slip[span][stuck]), axis=1)
    if np.median(slip) >= th.min_slip:
        return StuckCause.TRACTION
    torque = np.abs(samples.motor_torque[span][stuck])
    if np.median(torque) >= th.torque_fraction * motor_max_torque:
        return StuckCause.TORQUE
    return StuckCause.OTHER


def count_by_cause(episodes: list[StuckEpisode]) -> dict[str, int]:
    """Number of episodes of each cause, every cause present (0 when none)."""
    counts = {cause.value: 0 for cause in StuckCause}
    for episode in episodes:
        counts[episode.cause.value] += 1
    return counts
