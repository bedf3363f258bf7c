"""The paper's deterministic Go/No-Go labeler (section II.C, eq. 1-5). ROS-free.

The proprioceptive stream is cut into windows of ``window`` seconds every ``hop``
seconds. For each window:

- **v(t)**, the vertical vibration, is the IMU's ``linear_acceleration.z`` with the
  window's own mean removed: that mean is gravity (times the cosine of the tilt, so it
  follows the slope) plus any slow vertical acceleration, neither of which is
  vibration. V_RMS of a window is then the RMS of v over it (its standard deviation).
- **Eq. 1, the main condition.** The paper writes V_RMS(t_i) < 1/2 V_RMS(w) with the
  right side taken over the window shifted by w, but also says what it detects: "a
  drop in vibrational input due to the immobilization". Read literally (the tested
  window compared with the *next* one) it would flag the quiet window *before* a rise
  in vibration, i.e. a start from rest. We read it the way that detects a drop: the
  tested window is the later one, and the reference is the window one w *earlier*
  (window k against window k - w/hop). A stop lasts longer than one window, and its
  second window would compare quiet with quiet, so the reference is latched
  (``latch_reference``): while the main condition holds, later windows keep comparing
  with the last reference taken while the vehicle moved (the latest latched window of the
  last w carries it on, so a window lost to a gap does not end a stop). The reference must exceed
  ``min_reference_rms`` (sensor noise of a vehicle at rest is no baseline), and the
  accelerator must be applied (its window statistic above ``accelerator_applied``;
  the paper says "above zero", the margin ignores controller noise). A window where
  the accelerator is released never latches, so a normal stop followed by a start does
  not look like a drop.
- **Eq. 2 and 3.** When the main condition holds, a window whose motor torque reaches
  ``torque_threshold`` is a torque-related No-Go (NOGO_TORQUE); else one whose
  accelerator reaches ``accelerator_threshold`` is a traction-related No-Go
  (NOGO_TRACTION). Both are LOW mobility ("the main and a secondary condition").
  "Peak motor torque" (the paper) is the ``peak_quantile`` quantile of |torque| over
  the window, and the accelerator uses the same statistic: a quantile ignores a
  single-sample spike but catches the top of a recovery sawtooth, whose mean is half
  its peak. |torque|: a reverse attempt (Clu. Ctrl) drives with negative torque.
- **Wheel spin** (ours, optional). With ``wheel_speed`` given and
  ``spin_wheel_speed`` > 0, a No-Go whose wheels turn at or above that surface speed
  is a traction No-Go even at full torque: the simulated motor gives full torque into
  a spinning wheel below its base speed, so torque alone would call it a stall.
- **Eq. 4 and 5.** The paper's 615 detected conditions split into 205 low, 190 medium
  and 220 high, so the half thresholds subdivide the windows where the main condition
  holds: accelerator >= threshold/2 or torque >= threshold/2 is MEDIUM; every other
  window is HIGH (Go). That reading is ``medium_requires_main: true``; the default
  (false) applies eq. 4-5 to every window that is not a No-Go (the other reading of "a
  subdivision of the Go conditions", measured better: config/learning.yaml says how).
  Medium and high windows have the cause GO.

Time base: the IMU's (the fastest stream). The vehicle state is held onto the IMU
stamps (zero-order hold: accelerator and torque are controller outputs, constant
between samples, and hold is what an online node can do). Windows cover the span
both streams cover; a window with fewer than ``min_coverage`` of its expected IMU
samples (a gap) gets no label and breaks the reference chain.

Events: one per segment of consecutive labeled windows with the same cause and
mobility, so every cause change starts one. A segment starts at its first window's
start and ends where the next segment starts (at a gap or the end of the data: at its
last window's end); windows overlap, so this tiles time by hops.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from ssma_learning.timebase import check_times, hold

# Sample times are sums of float periods: window edges get a little slack.
_TIME_EPS = 1e-9


class Mobility(enum.IntEnum):
    """ssma_msgs/MobilityEstimate's classes."""

    LOW = 0
    MEDIUM = 1
    HIGH = 2


class Cause(enum.IntEnum):
    """ssma_msgs/GoNoGo's causes."""

    GO = 0
    NOGO_TRACTION = 1
    NOGO_TORQUE = 2


@dataclasses.dataclass(frozen=True)
class LabelerConfig:
    """Window and thresholds of the labeler; config/learning.yaml ``labeler:`` overrides."""

    window: float = 1.0  #: s, the paper's w: length of a window and shift of eq. 1's reference
    hop: float = 0.5  #: s between window starts; window must be a whole number of hops
    drop_ratio: float = 0.5  #: eq. 1: V_RMS below this fraction of the reference is a drop
    latch_reference: bool = True  #: keep the last moving reference while the drop lasts
    min_reference_rms: float = 0.05  #: m/s^2, a reference below this (at rest) detects nothing
    accelerator_applied: float = 0.05  #: [0, 1] accelerator statistic above which it is applied
    accelerator_threshold: float = 0.8  #: [0, 1], eq. 3 (eq. 4 uses half)
    torque_threshold: float = 9.9  #: N m, eq. 2 (eq. 5 uses half); 0.9 x motor_max_torque 11 N m
    peak_quantile: float = 0.9  #: quantile of accelerator and |torque| over a window ("peak")
    spin_wheel_speed: float = 0.5  #: m/s wheel surface speed: a No-Go this fast is traction; <= 0 off
    medium_requires_main: bool = False  #: True: eq. 4-5 only where eq. 1 holds (the paper's 615 = 205+190+220; measured worse)
    min_coverage: float = 0.8  #: fraction of a window's expected IMU samples it needs
    max_gap: float = 5.0  #: s of windows lost to a gap that a latched stop survives

    def __post_init__(self) -> None:
        if self.window <= 0 or self.hop <= 0:
            raise ValueError(f"window and hop must be > 0, got {self.window}, {self.hop}")
        lag = self.window / self.hop
        if abs(lag - round(lag)) > 1e-6:
            raise ValueError(f"window {self.window} s must be a whole number of hops ({self.hop} s)")
        if not 0.0 < self.drop_ratio < 1.0:
            raise ValueError(f"drop_ratio must be in (0, 1), got {self.drop_ratio}")
        if not 0.0 <= self.peak_quantile <= 1.0:
            raise ValueError(f"peak_quantile must be in [0, 1], got {self.peak_quantile}")
        if not 0.0 < self.min_coverage <= 1.0:
            raise ValueError(f"min_coverage must be in (0, 1], got {self.min_coverage}")
        if self.max_gap < 0:
            raise ValueError(f"max_gap must be >= 0, got {self.max_gap}")
        if self.accelerator_threshold <= 0 or self.torque_threshold <= 0:
            raise ValueError("accelerator_threshold and torque_threshold must be > 0")

    @property
    def lag(self) -> int:
        """Windows between a window and its eq. 1 reference (w / hop)."""
        return round(self.window / self.hop)

    @property
    def max_gap_windows(self) -> int:
        """Windows lost to a gap that a latched stop survives (max_gap / hop)."""
        return int(math.floor(self.max_gap / self.hop + 1e-9))


@dataclasses.dataclass(frozen=True)
class WindowLabels:
    """Labeled windows as arrays of shape (n,), in time order. Unlabeled windows (gaps)
    have ``valid`` false, mobility and cause -1 and NaN statistics."""

    start: np.ndarray  #: s, first instant of the window
    end: np.ndarray  #: s, start + window
    valid: np.ndarray  #: bool: enough samples to label
    mobility: np.ndarray  #: int, Mobility
    cause: np.ndarray  #: int, Cause
    rms: np.ndarray  #: m/s^2, V_RMS of the window
    reference: np.ndarray  #: m/s^2, eq. 1's reference V_RMS (NaN: none)
    main: np.ndarray  #: bool, eq. 1 with the accelerator applied
    accelerator: np.ndarray  #: [0, 1], the window's accelerator statistic
    torque: np.ndarray  #: N m, the window's |torque| statistic
    wheel_speed: np.ndarray  #: m/s, median |wheel surface speed| (NaN: not given)

    def __len__(self) -> int:
        return int(self.start.size)


@dataclasses.dataclass(frozen=True)
class GoNoGoEvent:
    """The start of a segment whose condition differs from the last one (ssma_msgs/GoNoGo)."""

    stamp: float  #: s, start of the segment
    cause: Cause
    mobility: Mobility
    duration: float  #: s the segment lasted


@dataclasses.dataclass(frozen=True)
class LabelResult:
    windows: WindowLabels
    events: list[GoNoGoEvent]


def vibration_rms(values: np.ndarray) -> float:
    """V_RMS of a window of vertical acceleration: the RMS about its mean (gravity removed)."""
    values = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean((values - values.mean()) ** 2)))


def vibration_drop(rms: np.ndarray, applied: np.ndarray, cfg: LabelerConfig) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 1 with the accelerator applied, over windows in time order.

    Returns (main, reference): whether each window's V_RMS is below ``drop_ratio`` of its
    reference, the accelerator applied, and that reference (NaN where there is none).
    Window k's reference is window k - lag's V_RMS; with ``latch_reference``, once a
    window meets the main condition its reference is kept for every later window while
    the condition holds: the drop is one state of the vehicle (not one per chain of
    windows ``lag`` apart), and windows lost to a gap (NaN V_RMS, no label of their own)
    do not end it, for up to ``max_gap`` s of them: missing data is no sign of moving."""
    rms = np.asarray(rms, dtype=float)
    applied = np.asarray(applied, dtype=bool)
    n = rms.size
    main = np.zeros(n, dtype=bool)
    reference = np.full(n, np.nan)
    latched, missing = np.nan, 0  # the reference of the stop in progress; gap windows since
    for k in range(n):
        if np.isnan(rms[k]):
            missing += 1
            if missing > cfg.max_gap_windows:
                latched = np.nan
            continue
        missing = 0
        if cfg.latch_reference and not np.isnan(latched):
            reference[k] = latched
        elif k >= cfg.lag:
            reference[k] = rms[k - cfg.lag]
        ref = reference[k]
        if not (np.isnan(ref) or ref < cfg.min_reference_rms):
            main[k] = bool(applied[k]) and rms[k] < cfg.drop_ratio * ref
        latched = ref if main[k] else np.nan
    return main, reference


class GoNoGoLabeler:
    """Labels a proprioceptive stream into windows of low / medium / high mobility."""

    def __init__(self, config: LabelerConfig | None = None) -> None:
        self.config = config or LabelerConfig()

    def label(
        self,
        t_imu: np.ndarray,
        accel_z: np.ndarray,
        t_state: np.ndarray,
        accelerator: np.ndarray,
        motor_torque: np.ndarray,
        wheel_speed: np.ndarray | None = None,
    ) -> LabelResult:
        """Windows and events of one stream.

        ``accel_z`` (m/s^2, IMU linear_acceleration.z) is sampled at ``t_imu``;
        ``accelerator`` ([0, 1]), ``motor_torque`` (N m, signed) and the optional
        ``wheel_speed`` (m/s, wheel surface speed, e.g. mean |wheel_rpm| x 2 pi r / 60)
        at ``t_state``. Times in s, strictly increasing."""
        cfg = self.config
        t_imu = check_times(t_imu, "t_imu")
        t_state = check_times(t_state, "t_state")
        accel_z = _samples(accel_z, t_imu.size, "accel_z")
        accelerator = _samples(accelerator, t_state.size, "accelerator")
        torque = np.abs(_samples(motor_torque, t_state.size, "motor_torque"))
        wheel = None if wheel_speed is None else np.abs(_samples(wheel_speed, t_state.size, "wheel_speed"))

        starts = window_starts(t_imu, t_state, cfg.window, cfg.hop)
        n = starts.size
        stats = {name: np.full(n, np.nan) for name in ("rms", "accelerator", "torque", "wheel_speed")}
        valid = np.zeros(n, dtype=bool)
        if n:
            acc_held = hold(t_state, accelerator, t_imu)
            torque_held = hold(t_state, torque, t_imu)
            wheel_held = None if wheel is None else hold(t_state, wheel, t_imu)
            first = np.searchsorted(t_imu, starts - _TIME_EPS, side="left")
            after = np.searchsorted(t_imu, starts + cfg.window - _TIME_EPS, side="left")
            expected = cfg.window * _rate(t_imu)
            q = cfg.peak_quantile
            counts = after - first
            valid = counts >= max(2, cfg.min_coverage * expected - _TIME_EPS)
            # The windows of one sample count at once, a row each: the same reductions as one
            # window at a time (row-wise over contiguous rows), ~10x faster (proprio_node
            # labels its 12 s buffer at 10 Hz).
            for count in np.unique(counts[valid]):
                ks = np.flatnonzero(valid & (counts == count))
                rows = first[ks, None] + np.arange(count)
                z = accel_z[rows]
                stats["rms"][ks] = np.sqrt(np.mean((z - z.mean(axis=1, keepdims=True)) ** 2, axis=1))
                stats["accelerator"][ks] = np.quantile(acc_held[rows], q, axis=1)
                stats["torque"][ks] = np.quantile(torque_held[rows], q, axis=1)
                if wheel_held is not None:
                    stats["wheel_speed"][ks] = np.median(wheel_held[rows], axis=1)

        applied = valid & (stats["accelerator"] > cfg.accelerator_applied)
        main, reference = vibration_drop(stats["rms"], applied, cfg)
        mobility, cause = classify(main, stats["accelerator"], stats["torque"], stats["wheel_speed"], cfg)
        mobility[~valid] = -1
        cause[~valid] = -1
        windows = WindowLabels(
            start=starts,
            end=starts + cfg.window,
            valid=valid,
            mobility=mobility,
            cause=cause,
            rms=stats["rms"],
            reference=reference,
            main=main,
            accelerator=stats["accelerator"],
            torque=stats["torque"],
            wheel_speed=stats["wheel_speed"],
        )
        return LabelResult(windows=windows, events=events_of(windows))


def classify(
    main: np.ndarray,
    accelerator: np.ndarray,
    torque: np.ndarray,
    wheel_speed: np.ndarray,
    cfg: LabelerConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 2-5 over windows: (mobility, cause) as int arrays, from the main condition and
    the window statistics (NaN wheel speed: not given)."""
    main = np.asarray(main, dtype=bool)
    with np.errstate(invalid="ignore"):
        eq2 = torque >= cfg.torque_threshold
        eq3 = accelerator >= cfg.accelerator_threshold
        eq4 = accelerator >= cfg.accelerator_threshold / 2.0
        eq5 = torque >= cfg.torque_threshold / 2.0
        spinning = (wheel_speed >= cfg.spin_wheel_speed) if cfg.spin_wheel_speed > 0 else np.zeros_like(main)
    nogo = main & (eq2 | eq3)
    torque_nogo = nogo & eq2 & ~spinning
    half = (eq4 | eq5) & (main if cfg.medium_requires_main else True)

    mobility = np.full(main.shape, int(Mobility.HIGH), dtype=np.int64)
    mobility[half & ~nogo] = int(Mobility.MEDIUM)
    mobility[nogo] = int(Mobility.LOW)
    cause = np.full(main.shape, int(Cause.GO), dtype=np.int64)
    cause[nogo] = int(Cause.NOGO_TRACTION)
    cause[torque_nogo] = int(Cause.NOGO_TORQUE)
    return mobility, cause


def events_of(windows: WindowLabels) -> list[GoNoGoEvent]:
    """The event stream of labeled windows: one event per segment of equal (cause, mobility)."""
    events: list[GoNoGoEvent] = []
    seg_start = None  # index of the current segment's first window
    n = len(windows)
    for k in range(n + 1):
        ends_here = k == n or not windows.valid[k]
        if seg_start is not None and (
            ends_here
            or windows.cause[k] != windows.cause[seg_start]
            or windows.mobility[k] != windows.mobility[seg_start]
        ):
            end = windows.end[k - 1] if ends_here else windows.start[k]
            start = float(windows.start[seg_start])
            events.append(
                GoNoGoEvent(
                    stamp=start,
                    cause=Cause(int(windows.cause[seg_start])),
                    mobility=Mobility(int(windows.mobility[seg_start])),
                    duration=float(end) - start,
                )
            )
            seg_start = None
        if seg_start is None and not ends_here:
            seg_start = k
    return events


def window_starts(t_imu: np.ndarray, t_state: np.ndarray, window: float, hop: float) -> np.ndarray:
    """Starts of the windows that fit the span both streams cover. Each sample lasts one
    median period of its stream, so 10 s of 100 Hz samples hold windows up to t = 10 s."""
    if t_imu.size < 2 or t_state.size < 2:
        return np.zeros(0)
    t0 = max(t_imu[0], t_state[0])
    t_end = min(t_imu[-1] + 1.0 / _rate(t_imu), t_state[-1] + 1.0 / _rate(t_state))
    count = int(np.floor((t_end - t0 - window) / hop + 1e-6)) + 1
    return t0 + hop * np.arange(max(count, 0))


def _rate(t: np.ndarray) -> float:
    return float(1.0 / np.median(np.diff(t)))


def _samples(values, n: int, name: str) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.shape != (n,):
        raise ValueError(f"{name} has shape {values.shape}, not ({n},)")
    return values
