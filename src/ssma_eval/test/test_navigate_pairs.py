"""The navigation experiment's start-goal pairs: their distance, the mud on their straight line,
a way round it, and the same pairs from the same seed."""

import math

import numpy as np

from ssma_eval.navigate_pairs import OBSTACLE, PairConfig, make_pairs

RES = 0.25


def world(gap: bool) -> np.ndarray:
    """100 m x 100 m of high ground with a 6 m band of mud across x = 0, open for 10 m at the
    top when ``gap``."""
    n = 401
    classes = np.full((n, n), 2, dtype=np.uint8)
    x = np.arange(n) * RES - 50.0
    band = np.abs(x) < 3.0
    classes[:, band] = 0
    if gap:
        rows = np.flatnonzero(x > 30.0)
        classes[np.ix_(rows, np.flatnonzero(band))] = 2
    classes[200, 100] = OBSTACLE
    return classes


def test_pairs_cross_the_mud_and_have_a_way_round():
    config = PairConfig(pairs=6, seed=3)
    pairs = make_pairs(world(gap=True), None, (-50.0, -50.0), RES, config)
    assert len(pairs) == 6
    for p in pairs:
        assert config.min_distance <= p.distance <= config.max_distance
        assert p.low_m >= config.min_low_m
        assert (p.start_x < -3) != (p.goal_x < -3)  # the two sides of the band
        assert abs(p.start_yaw - math.atan2(p.goal_y - p.start_y, p.goal_x - p.start_x)) < 1e-9
        for x, y in ((p.start_x, p.start_y), (p.goal_x, p.goal_y)):
            assert abs(x) <= 42.0 and abs(y) <= 42.0  # the margin
    # The same seed, the same pairs; another seed, others.
    assert pairs == make_pairs(world(gap=True), None, (-50.0, -50.0), RES, config)
    assert pairs != make_pairs(world(gap=True), None, (-50.0, -50.0), RES, PairConfig(pairs=6, seed=4))


def test_no_pairs_where_the_mud_cannot_be_avoided():
    assert make_pairs(world(gap=False), None, (-50.0, -50.0), RES, PairConfig(pairs=3)) == []


def test_steep_ground_splits_the_world():
    # A wall of 30 deg slope across y = 0 (heights rise 0.58 m a metre over 4 m) and no gap in the
    # mud: start and goal must be joined by ground of at most 20 deg, none is.
    classes = world(gap=True)
    n = classes.shape[0]
    y = np.arange(n) * RES - 50.0
    heights = np.zeros((n, n), dtype=np.float32)
    ramp = np.clip(y + 2.0, 0.0, 4.0) * math.tan(math.radians(30))
    heights[:] = ramp[:, None]
    # The gap is at y > 30: beyond the wall for starts below it, so pairs only on the upper side.
    pairs = make_pairs(classes, heights, (-50.0, -50.0), RES, PairConfig(pairs=5, seed=1))
    assert pairs
    for p in pairs:
        assert p.start_y > 2.0 and p.goal_y > 2.0
