"""OnlineEstimator (proprio_node's core): the window an estimate covers does not depend on what
arrived after its end (the IMU and state callbacks interleave differently from run to run)."""

import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

from ssma_learning.features import SimFeatureConfig  # noqa: E402
from ssma_learning.labeling import GoNoGoLabeler, LabelerConfig  # noqa: E402
from ssma_learning.online import STATE_FIELDS, OnlineEstimator  # noqa: E402


class SumClassifier:
    """A stand-in for the LSTM: probabilities from the features' sums (any change shows)."""

    window = 50  # samples at 100 Hz: 0.5 s
    feature_names = SimFeatureConfig().names

    def predict_proba(self, x):
        s = np.array([x.sum(), np.abs(x).sum(), (x**2).sum()])
        e = np.exp(s / (1.0 + np.abs(s).max()))
        return e / e.sum()


def feed(est, t0, t1, imu_first=True):
    """IMU at 100 Hz and state at 50 Hz over [t0, t1); ``imu_first``: which stream leads."""
    # Values are functions of the stamp: a sample is the same whichever feed brings it.
    imu = [(round(t, 2), np.sin([t, 2 * t, 3 * t]), np.cos([t, 5 * t, 7 * t])) for t in np.arange(t0, t1 - 1e-9, 0.01)]
    state = [(round(t, 2), float(np.sin(11 * t))) for t in np.arange(t0, t1 - 1e-9, 0.02)]

    def add_imu(t, a, w):
        est.add_imu(t, a, w, (0.0, 0.0, 0.0, 1.0))

    def add_state(t, v):
        fields = {f: v for f in STATE_FIELDS}
        fields["wheel_rpm"] = (v, v, v, v)
        est.add_state(t, fields)

    for a in imu if imu_first else []:
        add_imu(*a)
    for s in state:
        add_state(*s)
    for a in [] if imu_first else imu:
        add_imu(*a)


def estimator():
    return OnlineEstimator(SumClassifier(), GoNoGoLabeler(LabelerConfig()))


def test_an_estimate_up_to_a_time_ignores_what_came_after():
    a, b = estimator(), estimator()
    feed(a, 0.0, 1.0)  # exactly up to the window's end, and a little state past it
    feed(a, 1.0, 1.04)
    feed(b, 0.0, 1.0, imu_first=False)
    feed(b, 1.0, 1.5, imu_first=False)  # half a second more of both streams
    ea, eb = a.estimate(end=1.0), b.estimate(end=1.0)
    assert ea.stamp == eb.stamp == 1.0 and ea.window_start == eb.window_start
    np.testing.assert_array_equal(ea.probabilities, eb.probabilities)
    newest = b.estimate()  # without an end: the newest window, which has moved on
    assert newest.stamp == 1.49 and not np.array_equal(newest.probabilities, eb.probabilities)


def test_the_due_sample_is_the_first_at_or_after_the_multiple():
    e = estimator()
    feed(e, 0.0, 0.3)
    assert e.first_imu_at_or_after(0.1) == 0.1
    assert e.first_imu_at_or_after(0.105) == 0.11
    assert e.first_imu_at_or_after(5.0) == 0.29  # none yet: the newest
    assert estimator().first_imu_at_or_after(1.0) == 1.0
