"""StampGuard: stale, future and out-of-order stamps, and the clock going back."""

import pytest

from ssma_learning.stamp_guard import StampGuard, StampLimits


class Clock:
    def __init__(self, t=0.0):
        self.t = t

    def __call__(self):
        return self.t


def test_limits_are_the_documented_ones_and_validated():
    assert (StampLimits().max_stamp_age, StampLimits().max_stamp_lead) == (5.0, 1.0)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="max_stamp_age"):
            StampLimits(max_stamp_age=bad)
        with pytest.raises(ValueError, match="max_stamp_lead"):
            StampLimits(max_stamp_lead=bad)


def test_stamps_inside_the_limits_pass_and_outside_are_named():
    clock = Clock(100.0)
    guard = StampGuard(StampLimits(max_stamp_age=5.0, max_stamp_lead=1.0), clock)
    assert guard.check(100.0) == (None, False)
    assert guard.check(95.0) == (None, False)  # exactly at the limits: accepted
    assert guard.check(101.0) == (None, False)
    assert guard.check(94.99) == ("stale_stamp", False)
    assert guard.check(0.0) == ("stale_stamp", False)  # unset stamp
    assert guard.check(float("nan")) == ("stale_stamp", False)
    assert guard.check(101.01) == ("future_stamp", False)
    clock.t = 0.0
    assert guard.check(0.0) == ("no_clock", True)  # the clock went back to 0: a restarted sim


def test_out_of_order_per_stream_and_the_clock_going_back():
    clock = Clock(10.0)
    guard = StampGuard(StampLimits(), clock)
    assert guard.check(9.9, "imu") == (None, False)
    assert guard.check(9.9, "imu") == ("out_of_order", False)  # a duplicate
    assert guard.check(9.8, "imu") == ("out_of_order", False)
    assert guard.check(9.8, "state") == (None, False)  # streams are independent
    assert guard.check(10.0, "imu") == (None, False)
    clock.t = 2.0  # rosbag play --loop starts its bag again
    assert guard.check(1.95, "imu") == (None, True)  # order starts afresh after a jump
    assert guard.jumps_back == 1
    assert guard.now() == (2.0, False)
    clock.t = 1.0
    assert guard.now() == (1.0, True)
    assert guard.jumps_back == 2
