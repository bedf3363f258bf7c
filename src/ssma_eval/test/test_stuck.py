"""Tests of stuck-episode detection on synthetic VehicleState streams at 50 Hz."""

import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_eval.stuck import (
    StateSamples,
    StuckCause,
    StuckThresholds,
    count_by_cause,
    detect_stuck,
)

RATE = 50.0  # Hz of /vehicle/state
MAX_TORQUE = 11.0  # N m, config/vehicle.yaml
DRIVING = (0.4, 1.5, 3.0, 0.02)  # accelerator, speed, torque, slip: moving freely


def stream(*segments, t0=0.0):
    """Samples from (duration, accelerator, speed, torque, slip) segments; slip is a
    number (all wheels) or four numbers."""
    rows = []
    for duration, accelerator, speed, torque, slip in segments:
        slip = np.broadcast_to(np.asarray(slip, dtype=float), (4,))
        rows += [(accelerator, speed, torque, *slip)] * round(duration * RATE)
    data = np.array(rows, dtype=float)
    t = t0 + np.arange(len(data)) / RATE
    return StateSamples(t, data[:, 0], data[:, 1], data[:, 2], data[:, 3:7])


def detect(samples, **thresholds):
    return detect_stuck(samples, MAX_TORQUE, StuckThresholds(**thresholds))


def test_one_episode_of_each_cause():
    samples = stream(
        (5.0, *DRIVING),
        (3.0, 1.0, 0.02, 10.5, 0.05),  # slope: motor at its limit, wheels still
        (4.0, *DRIVING),
        (2.0, 0.8, -0.03, 4.0, (0.9, 0.9, 0.5, 0.5)),  # mud: wheels spin
        (4.0, *DRIVING),
        (1.5, 0.6, 0.0, 6.0, 0.1),  # a tree: neither
        (2.0, *DRIVING),
    )
    episodes = detect(samples)
    assert [e.cause for e in episodes] == [
        StuckCause.TORQUE,
        StuckCause.TRACTION,
        StuckCause.OTHER,
    ]
    assert [(e.start, e.end) for e in episodes] == [
        pytest.approx((5.0, 8.0)),
        pytest.approx((12.0, 14.0)),
        pytest.approx((18.0, 19.5)),
    ]
    assert episodes[2].duration == pytest.approx(1.5)
    assert count_by_cause(episodes) == {"torque": 1, "traction": 1, "other": 1}


def test_near_misses_do_not_count():
    samples = stream(
        (2.0, *DRIVING),
        (0.96, 1.0, 0.0, 10.5, 0.0),  # 48 samples: 0.96 s, just short
        (2.0, *DRIVING),
        (3.0, 0.24, 0.0, 10.5, 0.0),  # accelerator just below 0.25: parked, not stuck
        (2.0, *DRIVING),
        (3.0, 1.0, 0.1, 10.5, 0.0),  # 0.1 m/s is moving (slowly)
        (2.0, *DRIVING),
        (0.6, 1.0, 0.0, 10.5, 0.0),  # two short stalls 0.5 s apart: not merged
        (0.5, *DRIVING),
        (0.6, 1.0, 0.0, 10.5, 0.0),
        (2.0, *DRIVING),
    )
    assert detect(samples) == []


def test_stalls_closer_than_the_merge_gap_join():
    samples = stream(
        (1.0, *DRIVING),
        (0.6, 1.0, 0.0, 4.0, 0.6),
        (0.4, *DRIVING),  # a 0.4 s lurch: the same episode
        (0.6, 1.0, 0.0, 4.0, 0.6),
        (1.0, *DRIVING),
    )
    (episode,) = detect(samples)
    assert (episode.start, episode.end) == pytest.approx((1.0, 2.6))
    # The medians run over the stalled samples, not the lurch between them.
    assert episode.cause is StuckCause.TRACTION


def test_torque_and_slip_thresholds():
    def cause(torque, slip):
        (episode,) = detect(stream((1.0, *DRIVING), (2.0, 1.0, 0.0, torque, slip)))
        return episode.cause

    assert cause(0.85 * MAX_TORQUE, 0.0) is StuckCause.TORQUE
    assert cause(0.84 * MAX_TORQUE, 0.0) is StuckCause.OTHER
    assert cause(-10.0, 0.0) is StuckCause.TORQUE  # reversing up a slope
    assert cause(5.0, 0.4) is StuckCause.TRACTION
    assert cause(5.0, (0.4, 0.4, 0.4, 0.38)) is StuckCause.OTHER  # mean 0.395
    assert cause(5.0, (-0.8, 0.8, -0.8, 0.0)) is StuckCause.TRACTION  # |slip| mean 0.6
    # Full torque into wheels that slip a little: the slope holds it, a torque stall.
    assert cause(10.0, 0.3) is StuckCause.TORQUE
    # Full torque into spinning wheels: the ground gives no grip, a traction loss.
    assert cause(10.5, 0.8) is StuckCause.TRACTION


def test_median_ignores_brief_spikes():
    samples = stream(
        (1.0, *DRIVING),
        (1.4, 1.0, 0.0, 10.0, 0.0),
        (0.6, 1.0, 0.0, 2.0, 0.0),  # torque drops for under half the episode
        (1.0, *DRIVING),
    )
    (episode,) = detect(samples)
    assert episode.cause is StuckCause.TORQUE


def test_episode_at_the_end_of_the_stream():
    (episode,) = detect(stream((1.0, *DRIVING), (1.0, 1.0, 0.0, 10.5, 0.0), t0=100.0))
    assert (episode.start, episode.end) == pytest.approx((101.0, 102.0))


def test_thresholds_are_configurable():
    samples = stream((1.0, *DRIVING), (0.8, 1.0, 0.0, 10.5, 0.0), (1.0, *DRIVING))
    assert detect(samples) == []
    (episode,) = detect(samples, min_duration=0.5)
    assert episode.duration == pytest.approx(0.8)


def test_samples_are_checked_and_sorted():
    assert detect(StateSamples.from_arrays([], [], [], [], np.zeros((0, 4)))) == []
    samples = StateSamples.from_arrays(
        t=[0.2, 0.0, 0.1],
        accelerator=[1.0, 0.0, 0.5],
        speed=[0.0, 1.0, 0.5],
        motor_torque=[1.0, 2.0, 3.0],
        wheel_slip=[[0.1] * 4, [0.2] * 4, [0.3] * 4],
    )
    assert samples.t.tolist() == [0.0, 0.1, 0.2]
    assert samples.motor_torque.tolist() == [2.0, 3.0, 1.0]
    assert samples.wheel_slip[:, 0].tolist() == [0.2, 0.3, 0.1]
    with pytest.raises(ValueError, match="decrease"):
        StateSamples(
            np.array([1.0, 0.0]),
            np.zeros(2),
            np.zeros(2),
            np.zeros(2),
            np.zeros((2, 4)),
        )
    with pytest.raises(ValueError, match="speed"):
        StateSamples(np.zeros(2), np.zeros(2), np.zeros(3), np.zeros(2), np.zeros((2, 4)))
