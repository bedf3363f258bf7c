"""Online proprioceptive estimation: a sliding buffer of IMU and vehicle-state samples,
the trained classifier on its newest window, and the Go/No-Go labeler's events. ROS-free.

The node (ssma_learning.ros.nodes.proprio_node) feeds samples in with their stamps and asks
for an estimate at its own rate; everything here takes explicit times.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from ssma_learning.checkpoint import MobilityClassifier
from ssma_learning.datasets import SimArrays, wheel_surface_speed, window_features
from ssma_learning.features import SimFeatureConfig
from ssma_learning.labeling import Cause, GoNoGoEvent, GoNoGoLabeler, Mobility
from ssma_learning.vehicle import VEHICLE

STATE_FIELDS = (
    "accelerator",
    "motor_torque",
    "direction",
    "brake",
    "speed",
    "motor_speed",
    "motor_current",
    "steering_angle",
)


@dataclasses.dataclass(frozen=True)
class OnlineConfig:
    rate: float = 100.0  #: Hz, the feature time base (the dataset's)
    buffer: float = 12.0  #: s of samples kept at least (labeler windows need a reference before them)
    max_gap: float = 0.5  #: s; a longer gap in the IMU resets the buffer
    wheel_radius: float = VEHICLE.wheel_radius  #: m, for the labeler's wheel-spin rule (0: off)


@dataclasses.dataclass
class Estimate:
    stamp: float  #: s, end of the window
    window_start: float
    probabilities: np.ndarray  #: (3,)
    label: int


class OnlineEstimator:
    """Keeps the newest samples and classifies the newest full window."""

    def __init__(self, classifier: MobilityClassifier, labeler: GoNoGoLabeler, config: OnlineConfig | None = None):
        self.classifier = classifier
        self.labeler = labeler
        self.config = config or OnlineConfig()
        self.features = SimFeatureConfig(names=tuple(classifier.feature_names), rate=self.config.rate)
        # At least the classifier's window (with its context, if its dataset had one).
        self._buffer = max(self.config.buffer, classifier.window / self.config.rate + 1.0)
        self._imu = collections.deque()
        self._state = collections.deque()
        self.dropped = 0  #: samples with NaN/inf, not used
        self.resets = 0  #: time went backwards or jumped: the buffer was emptied
        self._last_event_start = -math.inf
        self._last_cause = None

    def _check_time(self, t: float, queue: collections.deque) -> None:
        if queue and (t <= queue[-1][0] - 1e-9 or t - queue[-1][0] > self.config.max_gap and queue is self._imu):
            # A looped bag or a restarted sim: what was buffered is another stream.
            self.reset()

    def reset(self) -> None:
        self._imu.clear()
        self._state.clear()
        self._last_event_start = -math.inf
        self._last_cause = None
        self.resets += 1

    def add_imu(self, t: float, linear_acceleration, angular_velocity, orientation) -> bool:
        sample = np.concatenate([linear_acceleration, angular_velocity, orientation]).astype(float)
        if not (math.isfinite(t) and np.all(np.isfinite(sample))):
            self.dropped += 1
            return False
        self._check_time(t, self._imu)
        if self._imu and t <= self._imu[-1][0]:
            return False
        self._imu.append((t, sample))
        while self._imu and self._imu[0][0] < t - self._buffer:
            self._imu.popleft()
        return True

    def add_state(self, t: float, fields: dict) -> bool:
        """``fields``: STATE_FIELDS by name and ``wheel_rpm`` (4 values)."""
        values = np.array([float(fields[f]) for f in STATE_FIELDS] + [float(v) for v in fields["wheel_rpm"]])
        if not (math.isfinite(t) and np.all(np.isfinite(values))):
            self.dropped += 1
            return False
        if self._state and t < self._state[-1][0] - 1e-9:
            self.reset()
        if self._state and t <= self._state[-1][0]:
            return False
        self._state.append((t, values))
        while len(self._state) > 2 and self._state[1][0] < t - self._buffer:
            self._state.popleft()
        return True

    def _arrays(self) -> SimArrays | None:
        if len(self._imu) < 2 or len(self._state) < 2:
            return None
        t_imu = np.array([s[0] for s in self._imu])
        imu = np.array([s[1] for s in self._imu])
        t_state = np.array([s[0] for s in self._state])
        state = np.array([s[1] for s in self._state])
        return SimArrays(
            t_imu=t_imu,
            imu={"linear_acceleration": imu[:, 0:3], "angular_velocity": imu[:, 3:6], "orientation": imu[:, 6:10]},
            t_state=t_state,
            state={**{f: state[:, i] for i, f in enumerate(STATE_FIELDS)}, "wheel_rpm": state[:, -4:]},
        )

    def first_imu_at_or_after(self, t: float) -> float:
        """The stamp of the first buffered IMU sample at or after ``t`` (the newest if none is)."""
        for stamp, _ in self._imu:
            if stamp >= t - 1e-9:
                return stamp
        return self._imu[-1][0] if self._imu else t

    def _arrays_until(self, end: float) -> SimArrays | None:
        arrays = self._arrays()
        if arrays is None:
            return None
        n_imu = int(np.searchsorted(arrays.t_imu, end + 1e-9, side="right"))
        n_state = min(len(arrays.t_state), int(np.searchsorted(arrays.t_state, end - 1e-9, side="left")) + 1)
        if n_imu < 2 or n_state < 2:
            return None
        return SimArrays(
            t_imu=arrays.t_imu[:n_imu],
            imu={k: v[:n_imu] for k, v in arrays.imu.items()},
            t_state=arrays.t_state[:n_state],
            state={k: v[:n_state] for k, v in arrays.state.items()},
        )

    def estimate(self, end: float | None = None) -> Estimate | None:
        """The classification of the newest full window (with ``end``: of the window that ends at
        the newest IMU sample up to ``end``, with the state samples up to the first at or after it,
        whatever has come since: the same estimate however the two streams interleave), or None
        while too few samples are buffered."""
        arrays = self._arrays() if end is None else self._arrays_until(end)
        window = self.classifier.window
        length_s = window / self.config.rate
        if arrays is None or arrays.t_imu[-1] - arrays.t_imu[0] < length_s - 1.5 / self.config.rate:
            return None
        start = arrays.t_imu[-1] - (window - 1) / self.config.rate
        x = window_features(arrays, self.features, np.array([start]), window, self.config.rate)[0]
        p = self.classifier.predict_proba(x)
        return Estimate(float(arrays.t_imu[-1]), float(start), p, int(np.argmax(p)))

    def new_events(self) -> list[GoNoGoEvent]:
        """Go/No-Go events of windows completed since the last call (a change of cause)."""
        arrays = self._arrays()
        if arrays is None:
            return []
        wheel = None
        if self.config.wheel_radius > 0:
            wheel = wheel_surface_speed(arrays.state["wheel_rpm"], self.config.wheel_radius)
        try:
            result = self.labeler.label(
                arrays.t_imu,
                arrays.imu["linear_acceleration"][:, 2],
                arrays.t_state,
                arrays.state["accelerator"],
                arrays.state["motor_torque"],
                wheel,
            )
        except ValueError:
            return []
        w = result.windows
        out = []
        for k in np.flatnonzero(w.valid):
            if w.start[k] <= self._last_event_start + 1e-9:
                continue
            self._last_event_start = float(w.start[k])
            cause = Cause(int(w.cause[k]))
            if cause != self._last_cause:
                out.append(GoNoGoEvent(float(w.start[k]), cause, Mobility(int(w.mobility[k])), 0.0))
                self._last_cause = cause
        return out
