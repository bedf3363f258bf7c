"""Tests of the Go/No-Go labeler (paper eq. 1-5) on synthetic streams with known answers.

The IMU runs at 100 Hz and the vehicle state at 50 Hz. A segment's vertical vibration
is a 13 Hz sine on top of gravity with a given RMS: 13 periods fit every 1 s window and
6.5 every 0.5 s hop, so a window inside one segment has exactly that RMS.
"""

import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_learning.config import ConfigError, from_mapping, load_yaml  # noqa: E402
from ssma_learning.labeling import (  # noqa: E402
    Cause,
    GoNoGoLabeler,
    LabelerConfig,
    Mobility,
    classify,
    vibration_drop,
    vibration_rms,
)

IMU_RATE, STATE_RATE, G = 100.0, 50.0, 9.81
DRIVE = (4.0, 1.0, 0.3, 3.0)  # s, V_RMS m/s^2, accelerator, torque N m: moving freely, below eq. 4-5
REPO = pathlib.Path(__file__).resolve().parents[3]

#: The paper's reading of eq. 4-5 (medium only where eq. 1 holds); the default, as shipped in
#: config/learning.yaml, applies them to every window that is not a No-Go.
PAPER_READING = {"medium_requires_main": True}

HIGH, MEDIUM, LOW = int(Mobility.HIGH), int(Mobility.MEDIUM), int(Mobility.LOW)
GO, TRACTION, TORQUE = int(Cause.GO), int(Cause.NOGO_TRACTION), int(Cause.NOGO_TORQUE)


def stream(*segments, wheel=None):
    """(t_imu, accel_z, t_state, accelerator, torque, wheel speed) from segments of
    (duration s, V_RMS, accelerator, torque); ``wheel``: one wheel speed per segment."""
    duration = sum(s[0] for s in segments)
    t_imu = np.arange(round(duration * IMU_RATE)) / IMU_RATE
    t_state = np.arange(round(duration * STATE_RATE)) / STATE_RATE
    bounds = np.cumsum([0.0] + [s[0] for s in segments])

    def per_segment(t, column):
        index = np.searchsorted(bounds, t + 1e-9, side="right") - 1
        return np.asarray([s[column] for s in segments])[index]

    accel_z = G + np.sqrt(2.0) * per_segment(t_imu, 1) * np.sin(2 * np.pi * 13.0 * t_imu)
    wheel_speed = None
    if wheel is not None:
        wheel_speed = np.asarray(wheel)[np.searchsorted(bounds, t_state + 1e-9, side="right") - 1]
    return t_imu, accel_z, t_state, per_segment(t_state, 2), per_segment(t_state, 3), wheel_speed


def label(*segments, wheel=None, **config):
    t_imu, az, t_state, acc, torque, wheel_speed = stream(*segments, wheel=wheel)
    return GoNoGoLabeler(LabelerConfig(**config)).label(t_imu, az, t_state, acc, torque, wheel_speed)


def test_windows_cover_the_stream_every_hop():
    w = label(DRIVE, (4.0, 1.0, 0.5, 3.0)).windows
    assert len(w) == 15  # 8 s: starts 0.0 ... 7.0 every 0.5 s
    np.testing.assert_allclose(w.start, np.arange(15) * 0.5)
    np.testing.assert_allclose(w.end - w.start, 1.0)
    np.testing.assert_allclose(w.rms, 1.0, rtol=1e-9)  # gravity removed: only the vibration
    assert w.valid.all()


def test_vibration_rms_removes_gravity_and_tilt():
    t = np.arange(100) / IMU_RATE
    vibration = 0.3 * np.sqrt(2.0) * np.sin(2 * np.pi * 13.0 * t)
    assert vibration_rms(G + vibration) == pytest.approx(0.3, rel=1e-9)
    assert vibration_rms(G * np.cos(0.3) + vibration) == pytest.approx(0.3, rel=1e-9)


def test_eq1_drop_against_the_window_one_w_earlier_latched():
    cfg = LabelerConfig()  # lag 2 windows
    rms = np.array([1.0, 1.0, 1.0, 0.4, 0.4, 0.4, 0.4])
    main, ref = vibration_drop(rms, np.ones(7, dtype=bool), cfg)
    np.testing.assert_array_equal(main, [False, False, False, True, True, True, True])
    np.testing.assert_allclose(ref, [np.nan, np.nan, 1.0, 1.0, 1.0, 1.0, 1.0])  # 5, 6: latched


def test_eq1_latch_survives_a_lost_window():
    # Stuck from window 3; window 5 is lost (a gap in the bag). With lag 2 the windows
    # 6, 8, ... would compare with 5's NaN: the latch of window 4 carries the stop on.
    cfg = LabelerConfig()
    rms = np.array([1.0, 1.0, 1.0, 0.4, 0.4, np.nan, 0.4, 0.4, 0.4, 0.4])
    main, ref = vibration_drop(rms, np.ones(10, dtype=bool), cfg)
    np.testing.assert_array_equal(main, [False, False, False, True, True, False, True, True, True, True])
    np.testing.assert_allclose(ref[[3, 4, 6, 7, 8, 9]], 1.0)  # window 5: no reference of its own
    # A loud window (8: it moved) ends the stop; window 9 compares with window 7 again.
    rms[8] = 1.0
    main, ref = vibration_drop(rms, np.ones(10, dtype=bool), cfg)
    np.testing.assert_array_equal(main[6:], [True, True, False, False])
    assert ref[9] == rms[7]
    # Longer gaps: the latch survives max_gap (5 s: 10 windows), not more.
    for lost, latched in ((10, True), (11, False)):
        rms = np.array([1.0, 1.0, 1.0, 0.4] + [np.nan] * lost + [0.4, 0.4])
        main, _ = vibration_drop(rms, np.ones(rms.size, dtype=bool), cfg)
        assert main[-1] == latched and main[-2] == latched, lost


def test_eq1_without_latch_compares_with_the_previous_window_only():
    rms = np.array([1.0, 1.0, 1.0, 0.4, 0.4, 0.4, 0.4])
    main, ref = vibration_drop(rms, np.ones(7, dtype=bool), LabelerConfig(latch_reference=False))
    np.testing.assert_array_equal(main, [False, False, False, True, True, False, False])
    np.testing.assert_allclose(ref[5:], [0.4, 0.4])


def test_eq1_boundary_is_strict_and_needs_a_moving_reference_and_the_accelerator():
    cfg = LabelerConfig()
    applied = np.ones(3, dtype=bool)
    assert not vibration_drop(np.array([1.0, 9.0, 0.5]), applied, cfg)[0][2]  # exactly half: no drop
    assert vibration_drop(np.array([1.0, 9.0, 0.4999]), applied, cfg)[0][2]
    assert not vibration_drop(np.array([0.04, 9.0, 0.001]), applied, cfg)[0][2]  # reference at rest
    assert not vibration_drop(np.array([1.0, 9.0, 0.1]), np.array([True, True, False]), cfg)[0][2]


def test_eq1_eq2_torque_nogo():
    w = label(DRIVE, (4.0, 0.05, 1.0, 10.5)).windows
    # Window 7 (3.5-4.5 s) straddles the stop: V_RMS sqrt((1 + 0.05^2) / 2) > 1/2, so no
    # drop; its peak accelerator (1.0) is past half the threshold: medium (eq. 4).
    np.testing.assert_array_equal(w.main, [False] * 8 + [True] * 7)
    np.testing.assert_array_equal(w.mobility, [HIGH] * 7 + [MEDIUM] + [LOW] * 7)
    # In the paper's reading, without a drop window 7 is high.
    np.testing.assert_array_equal(label(DRIVE, (4.0, 0.05, 1.0, 10.5), **PAPER_READING).windows.mobility, [HIGH] * 8 + [LOW] * 7)
    np.testing.assert_array_equal(w.cause, [GO] * 8 + [TORQUE] * 7)
    # (6.5 periods a half: each half's mean is not quite 0, hence the tolerance)
    assert w.rms[7] == pytest.approx(np.sqrt((1.0 + 0.05**2) / 2.0), rel=2e-3)
    # The reference is one w (two hops) back, latched: window 8 detected the stop against
    # window 6, and every later window keeps that reference while the stop lasts.
    np.testing.assert_allclose(w.reference[8:], 1.0)


def test_eq1_eq3_traction_nogo():
    w = label(DRIVE, (4.0, 0.05, 1.0, 3.0)).windows
    np.testing.assert_array_equal(w.mobility, [HIGH] * 7 + [MEDIUM] + [LOW] * 7)  # 7: no drop, accelerator 1
    np.testing.assert_array_equal(w.cause, [GO] * 8 + [TRACTION] * 7)


def test_eq4_half_accelerator_is_medium():
    w = label(DRIVE, (4.0, 0.05, 0.45, 3.0)).windows
    np.testing.assert_array_equal(w.mobility, [HIGH] * 7 + [MEDIUM] * 8)  # window 7 peaks at 0.45 too
    np.testing.assert_array_equal(w.cause, [GO] * 15)
    w = label(DRIVE, (4.0, 0.05, 0.45, 3.0), **PAPER_READING).windows
    np.testing.assert_array_equal(w.mobility, [HIGH] * 8 + [MEDIUM] * 7)  # only after the drop


def test_eq5_half_torque_is_medium():
    w = label(DRIVE, (4.0, 0.05, 0.2, 5.0)).windows
    np.testing.assert_array_equal(w.mobility, [HIGH] * 7 + [MEDIUM] * 8)
    w = label(DRIVE, (4.0, 0.05, 0.2, 5.0), **PAPER_READING).windows
    np.testing.assert_array_equal(w.mobility, [HIGH] * 8 + [MEDIUM] * 7)


def test_drop_below_half_thresholds_is_high():
    w = label(DRIVE, (4.0, 0.05, 0.2, 2.0)).windows
    assert w.main[8:].all()
    np.testing.assert_array_equal(w.mobility, [HIGH] * 15)


def test_no_drop_is_high_even_at_full_torque_and_accelerator_in_the_paper_reading():
    w = label(DRIVE, (4.0, 1.0, 1.0, 10.5), **PAPER_READING).windows
    np.testing.assert_array_equal(w.mobility, [HIGH] * 15)
    np.testing.assert_array_equal(w.cause, [GO] * 15)


def test_half_thresholds_everywhere_by_default():
    w = label(DRIVE, (4.0, 1.0, 1.0, 10.5)).windows
    np.testing.assert_array_equal(w.mobility, [HIGH] * 7 + [MEDIUM] * 8)  # window 7 reaches 10.5 N m
    np.testing.assert_array_equal(w.cause, [GO] * 15)


def test_no_accelerator_no_nogo_even_with_the_drop():
    w = label(DRIVE, (4.0, 0.05, 0.0, 10.5)).windows
    assert not w.main[8:].any()
    np.testing.assert_array_equal(w.cause, [GO] * 15)  # no No-Go: the torque alone makes it medium
    np.testing.assert_array_equal(w.mobility, [HIGH] * 7 + [MEDIUM] * 8)
    np.testing.assert_array_equal(label(DRIVE, (4.0, 0.05, 0.0, 10.5), **PAPER_READING).windows.mobility, [HIGH] * 15)


def test_a_normal_stop_and_start_is_not_a_drop():
    stop, start = (3.0, 0.02, 0.0, 0.0), (3.0, 0.05, 1.0, 10.5)  # then a start from rest at full torque
    w = label(DRIVE, stop, start).windows
    assert not w.main.any()


def test_thresholds_are_inclusive_at_their_exact_values():
    cfg = LabelerConfig()  # accelerator 0.8 (0.4), torque 9.9 N m (4.95)
    main = np.ones(8, dtype=bool)
    acc = np.array([0.0, 0.8, 0.7999, 0.4, 0.3999, 0.0, 0.0, 0.8])
    torque = np.array([9.9, 0.0, 0.0, 0.0, 0.0, 4.95, 4.9499, 9.9])
    mobility, cause = classify(main, acc, torque, np.full(8, np.nan), cfg)
    np.testing.assert_array_equal(mobility, [LOW, LOW, MEDIUM, MEDIUM, HIGH, MEDIUM, HIGH, LOW])
    np.testing.assert_array_equal(cause, [TORQUE, TRACTION, GO, GO, GO, GO, GO, TORQUE])


def test_peak_quantile_catches_the_top_of_a_recovery_sawtooth():
    t_imu, az, t_state, _, torque, _ = stream(DRIVE, (4.0, 0.05, 0.0, 3.0))
    sawtooth = np.where(t_state >= 4.0, np.mod(t_state, 1.0), 0.5)  # 0 -> 1 every second, mean 0.5
    w = GoNoGoLabeler().label(t_imu, az, t_state, sawtooth, torque).windows
    assert w.accelerator[8] == pytest.approx(0.9, abs=0.02)
    np.testing.assert_array_equal(w.cause[8:], [TRACTION] * 7)


def test_spinning_wheels_make_a_full_torque_nogo_a_traction_one():
    stuck = (4.0, 0.05, 1.0, 10.5)
    assert (label(DRIVE, stuck, wheel=[1.5, 2.0]).windows.cause[8:] == TRACTION).all()
    assert (label(DRIVE, stuck, wheel=[1.5, 0.1]).windows.cause[8:] == TORQUE).all()
    assert (label(DRIVE, stuck, wheel=[1.5, 2.0], spin_wheel_speed=0.0).windows.cause[8:] == TORQUE).all()


def test_events_start_where_cause_or_mobility_changes():
    result = label(DRIVE, (4.0, 0.05, 1.0, 10.5), (3.0, 1.0, 0.5, 3.0))
    events = [(e.stamp, e.cause, e.mobility, round(e.duration, 9)) for e in result.events]
    # Windows 8-14 (4.0-8.0 s) are stuck; 15 and 16 straddle the restart (their RMS is
    # above half the latched reference), and the drive goes on to the end at 11 s at an
    # accelerator of 0.5 (medium); window 7 straddles the stop (no drop, accelerator 1: medium).
    assert events == [
        (0.0, Cause.GO, Mobility.HIGH, 3.5),
        (3.5, Cause.GO, Mobility.MEDIUM, 0.5),
        (4.0, Cause.NOGO_TORQUE, Mobility.LOW, 3.5),
        (7.5, Cause.GO, Mobility.MEDIUM, 3.5),
    ]
    paper = label(DRIVE, (4.0, 0.05, 1.0, 10.5), (3.0, 1.0, 0.5, 3.0), **PAPER_READING)
    assert [(e.stamp, e.mobility) for e in paper.events] == [(0.0, Mobility.HIGH), (4.0, Mobility.LOW), (7.5, Mobility.HIGH)]


def test_a_gap_leaves_windows_unlabeled_and_splits_events():
    t_imu, az, t_state, acc, torque, _ = stream((8.0, 1.0, 0.5, 3.0))
    keep = (t_imu < 3.0) | (t_imu >= 4.5)
    result = GoNoGoLabeler().label(t_imu[keep], az[keep], t_state, acc, torque)
    w = result.windows
    np.testing.assert_array_equal(np.flatnonzero(~w.valid), [5, 6, 7, 8])  # starts 2.5 ... 4.0: half empty
    assert (w.mobility[~w.valid] == -1).all()
    assert [(e.stamp, e.duration) for e in result.events] == [(0.0, 3.0), (4.5, 3.5)]


def test_the_state_is_held_onto_the_imu_stamps():
    t_imu, az, _, _, _, _ = stream((4.0, 1.0, 0.5, 3.0))
    t_state = np.array([0.0, 1.25, 4.0])  # accelerator 0.1 until 1.25 s, then 0.9 (linear: a ramp)
    w = GoNoGoLabeler().label(t_imu, az, t_state, np.array([0.1, 0.9, 0.9]), np.zeros(3)).windows
    np.testing.assert_allclose(w.accelerator[:3], [0.1, 0.9, 0.9])  # windows 0-1, 0.5-1.5, 1-2 s


def test_config_from_yaml_overrides_defaults_and_rejects_unknown_keys():
    cfg = from_mapping(LabelerConfig, {"window": 2.0, "hop": 0.5, "torque_threshold": 10}, "labeler")
    assert (cfg.window, cfg.lag, cfg.torque_threshold, cfg.accelerator_threshold) == (2.0, 4, 10.0, 0.8)
    with pytest.raises(ConfigError, match="labeler.windw"):
        from_mapping(LabelerConfig, {"windw": 2.0}, "labeler")
    with pytest.raises(ConfigError, match="whole number of hops"):
        from_mapping(LabelerConfig, {"window": 1.0, "hop": 0.3}, "labeler")


def test_the_repository_config_loads():
    config = load_yaml(REPO / "config" / "learning.yaml")
    cfg = from_mapping(LabelerConfig, config.get("labeler"), "labeler")
    assert cfg.torque_threshold == pytest.approx(9.9)


def test_window_statistics_are_those_of_each_window_alone():
    """The windows are reduced a sample count at a time: each window's V_RMS, peaks and wheel
    speed must be exactly what the window alone gives (jittered stamps and a gap: windows of
    several sample counts, some too sparse to count)."""
    rng = np.random.default_rng(3)
    t_imu = np.cumsum(rng.uniform(0.008, 0.012, 3000))
    t_imu = np.concatenate([t_imu[:1200], t_imu[1500:] + 0.0])  # a 3 s hole: sparse windows
    t_state = np.cumsum(rng.uniform(0.018, 0.022, 1500))
    az = G + rng.normal(0.0, 1.0, t_imu.size)
    acc, torque = rng.uniform(0, 1, t_state.size), rng.normal(0, 5, t_state.size)
    wheel = rng.uniform(0, 3, t_state.size)
    cfg = LabelerConfig()
    w = GoNoGoLabeler(cfg).label(t_imu, az, t_state, acc, torque, wheel).windows
    assert w.valid.sum() > 20 and (~w.valid).sum() > 0
    held = {  # each IMU sample: the newest state sample at or before it
        name: v[np.clip(np.searchsorted(t_state, t_imu, side="right") - 1, 0, None)]
        for name, v in (("acc", acc), ("torque", np.abs(torque)), ("wheel", wheel))
    }
    counts = set()
    for k in np.flatnonzero(w.valid):
        span = (t_imu >= w.start[k] - 1e-9) & (t_imu < w.start[k] + cfg.window - 1e-9)
        counts.add(int(span.sum()))
        assert w.rms[k] == vibration_rms(az[span])
        assert w.accelerator[k] == np.quantile(held["acc"][span], cfg.peak_quantile)
        assert w.torque[k] == np.quantile(held["torque"][span], cfg.peak_quantile)
        assert w.wheel_speed[k] == np.median(held["wheel"][span])
    assert len(counts) > 2  # several sample counts: the grouping is exercised
