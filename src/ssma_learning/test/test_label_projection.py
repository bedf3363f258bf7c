"""Label projection: estimates painted into earlier BEV frames land on the cells driven over."""

import math

import numpy as np
import pytest

from ssma_learning.bev import BevConfig
from ssma_learning.bev_labels import IGNORE
from ssma_learning.label_projection import (
    FrameLabeler,
    FrameRays,
    PoseHistory,
    ProjectionConfig,
    euler_of,
    footprint_cells,
    footprint_cells_seen,
    mask_from_votes,
    rotations,
    to_frame,
)

BORDER = 6.0  # m ahead of the start: low (0) before, high (2) after
WINDOW = 1.0  # s, the LSTM's window
RATE = 10.0  # Hz of estimates
HALF_WIDTH = 0.77 / 2
#: a labeler that leaves a cell unlabeled unless 80 % of its votes agree
DISPUTED = ProjectionConfig(min_share=0.8)


def drive(speed, duration, start=(0.0, 0.0, 0.0), lateral=0.0, rate_pose=50.0):
    """Poses of a straight drive from ``start`` along its heading, ``lateral`` m to its left."""
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate_pose)
    x0, y0, yaw = start
    c, s = math.cos(yaw), math.sin(yaw)
    d = speed * t
    return t, x0 + c * d - s * lateral, y0 + s * d + c * lateral, np.full_like(t, yaw)


def replay(speed, duration, start=(0.0, 0.0, 0.0), lateral=0.0, frame_times=(0.0,), frame_pose=None, config=None):
    """Feeds a drive over the border into a FrameLabeler; the simulated LSTM labels a window with
    the class under the vehicle at the window's middle. Returns (retired frames, labeler)."""
    poses = PoseHistory()
    labeler = FrameLabeler(BevConfig(), poses, config or ProjectionConfig())
    t, x, y, yaw = drive(speed, duration, start, lateral)
    out, frames = [], list(frame_times)
    next_estimate = WINDOW
    for k in range(len(t)):
        poses.add(t[k], x[k], y[k], yaw[k])
        while frames and frames[0] <= t[k]:
            out += labeler.add_frame(frames.pop(0), pose=frame_pose)
        if t[k] >= next_estimate - 1e-9:
            mid = t[k] - 0.5 * WINDOW
            label = 0 if speed * mid < BORDER else 2
            out += labeler.add_estimate(t[k] - WINDOW, t[k], label, np.eye(3)[label])
            next_estimate += 1.0 / RATE
    return out + labeler.flush(), labeler


def row_x(cfg):
    return cfg.x_max - (np.arange(cfg.rows) + 0.5) * cfg.resolution


def col_y(cfg):
    return cfg.y_max - (np.arange(cfg.cols) + 0.5) * cfg.resolution


@pytest.mark.parametrize("speed", [0.5, 1.0, 1.5, 2.0])
def test_straight_drive_puts_the_border_on_its_row_at_any_speed(speed):
    """Within a pixel, or the spacing of the estimates: at 10 Hz they are speed / 10 m apart, and
    the border can be no sharper than half of that (plus half a cell for the cell centres)."""
    cfg = BevConfig()
    duration = (cfg.x_max + 1.0) / speed + WINDOW
    out, _ = replay(speed, duration)
    assert len(out) == 1 and out[0].reason == "left"
    mask = out[0].mask
    xs, ys = row_x(cfg), col_y(cfg)
    centre = np.abs(ys) < HALF_WIDTH - cfg.resolution
    tol = max(cfg.resolution, 0.5 * (speed / RATE + cfg.resolution)) + 1e-9
    # Every row of the view is driven over; rows farther than tol from the border carry its side's class.
    lo_rows = xs < BORDER - tol
    hi_rows = xs > BORDER + tol
    assert np.all(mask[np.ix_(lo_rows, centre)] == 0)
    assert np.all(mask[np.ix_(hi_rows, centre)] == 2)
    border_rows = ~lo_rows & ~hi_rows
    assert set(np.unique(mask[np.ix_(border_rows, centre)])) <= {0, 2, IGNORE}
    # Beside the track nothing is labeled.
    off = np.abs(ys) > HALF_WIDTH + cfg.resolution
    assert np.all(mask[:, off] == IGNORE)
    assert (mask != IGNORE).sum() == pytest.approx(cfg.rows * (0.77 / cfg.resolution), rel=0.12)


@pytest.mark.parametrize("speed", [0.5, 1.0, 2.0])
def test_min_share_leaves_the_disputed_band_at_a_border_unlabeled_and_nothing_wrong(speed):
    """With min_share 0.8 a cell near the border, painted by windows on both sides, stays IGNORE
    unless 80 % of them agree: no cell of the track carries the other side's class, and the
    unlabeled band is no wider than one estimate's swept footprint (window path + length)."""
    cfg = BevConfig()
    (frame,), _ = replay(speed, (cfg.x_max + 1.0) / speed + WINDOW, config=DISPUTED)
    mask, xs = frame.mask, row_x(cfg)
    centre = np.abs(col_y(cfg)) < HALF_WIDTH - cfg.resolution
    track = mask[:, centre]
    truth = np.where(xs < BORDER, 0, 2)[:, None]
    labeled = track != IGNORE
    assert np.all(track[labeled] == np.broadcast_to(truth, track.shape)[labeled])
    band = xs[~labeled.all(axis=1)]
    assert len(band) > 0 and band.min() < BORDER < band.max()  # the border itself is disputed
    assert band.max() - band.min() <= speed * WINDOW + 1.30 + cfg.resolution
    # Outside the band every row of the track is labeled.
    assert labeled[(xs < band.min()) | (xs > band.max())].all()
    majority, _ = replay(speed, (cfg.x_max + 1.0) / speed + WINDOW)
    assert (majority[0].mask != IGNORE).sum() > (mask != IGNORE).sum()


def test_turned_and_offset_frame_labels_the_columns_driven_over():
    """Frame at an arbitrary map pose; the vehicle drives parallel to its heading, 1.5 m to its left."""
    cfg = BevConfig()
    start = (3.0, -7.0, 2.3)
    out, _ = replay(1.0, cfg.x_max + 2.0, start=start, lateral=1.5, frame_pose=start)
    mask = out[0].mask
    ys = col_y(cfg)
    labeled_cols = np.flatnonzero((mask != IGNORE).any(axis=0))
    # Column 0 is the leftmost (+y): the track is left of centre, at small column indices.
    assert ys[labeled_cols].min() == pytest.approx(1.5 - HALF_WIDTH, abs=cfg.resolution)
    assert ys[labeled_cols].max() == pytest.approx(1.5 + HALF_WIDTH, abs=cfg.resolution)
    xs = row_x(cfg)
    assert np.all(mask[xs < BORDER - cfg.resolution][:, labeled_cols[1:-1]] == 0)
    assert np.all(mask[xs > BORDER + cfg.resolution][:, labeled_cols[1:-1]] == 2)


def test_stopped_vehicle_labels_nothing_ahead():
    poses = PoseHistory()
    labeler = FrameLabeler(BevConfig(), poses)
    for k in range(501):  # 10 s standing at the origin
        t = k * 0.02
        poses.add(t, 0.0, 0.0, 0.0)
        if k % 10 == 0:
            labeler.add_frame(t)
        if t >= WINDOW and k % 5 == 0:
            assert labeler.add_estimate(t - WINDOW, t, 0, np.eye(3)[0]) == []
    assert all(f.votes.sum() == 0 for f in labeler.pending)
    assert labeler.flush() == []
    assert labeler.stats["unlabeled"] == labeler.stats["frames"] == 51


def test_invalid_cells_stay_unlabeled():
    cfg = BevConfig()
    valid = np.ones((cfg.rows, cfg.cols), bool)
    valid[: cfg.rows // 2] = False  # far half outside the camera's view
    poses = PoseHistory()
    labeler = FrameLabeler(cfg, poses)
    t, x, y, yaw = drive(1.0, cfg.x_max + 2.0)
    poses.add(t[0], x[0], y[0], yaw[0])
    retired = labeler.add_frame(0.0, valid=valid)
    for k in range(1, len(t)):
        poses.add(t[k], x[k], y[k], yaw[k])
        if k % 5 == 0 and t[k] >= WINDOW:
            retired += labeler.add_estimate(t[k] - WINDOW, t[k], 1)
    (frame,) = retired + labeler.flush()
    assert np.all(frame.mask[~valid] == IGNORE)
    assert (frame.mask[valid] == 1).sum() > 0.9 * (cfg.rows // 2) * (0.77 / cfg.resolution)


def test_conflicting_votes_majority_or_nothing():
    votes = np.array([[[3, 0, 1], [2, 0, 2]], [[0, 0, 0], [0, 5, 4]]], np.uint16)
    assert mask_from_votes(votes, 0.5).tolist() == [[0, IGNORE], [IGNORE, 1]]
    assert mask_from_votes(votes, 0.6).tolist() == [[0, IGNORE], [IGNORE, IGNORE]]  # 5/9 is not > 0.6
    assert mask_from_votes(votes, 0.0).tolist() == [[0, IGNORE], [IGNORE, 1]]  # a tie never labels


def test_two_estimates_that_disagree_leave_a_tie_unlabeled_until_a_third_decides():
    cfg = BevConfig()
    poses = PoseHistory(max_gap=10.0)  # poses seconds apart: no gap to this test
    labeler = FrameLabeler(cfg, poses)
    poses.add(0.0, 0.0, 0.0, 0.0)
    labeler.add_frame(0.0)
    poses.add(5.0, 5.0, 0.0, 0.0)
    poses.add(6.0, 6.0, 0.0, 0.0)
    labeler.add_estimate(5.0, 5.0, 0)  # a single pose: the footprint centred 5 m ahead
    labeler.add_estimate(5.0, 5.0, 2)
    frame = labeler.pending[0]
    r, c = (int(round(v)) for v in cfg.cell_of(5.0, 0.0))
    assert mask_from_votes(frame.votes, 0.5)[r, c] == IGNORE
    labeler.add_estimate(5.0, 5.0, 2)
    assert mask_from_votes(frame.votes, 0.5)[r, c] == 2
    assert frame.votes[r, c].tolist() == [1, 0, 2]


def test_frame_never_reached_retires_after_max_delay():
    cfg = ProjectionConfig(max_delay=5.0)
    poses = PoseHistory()
    labeler = FrameLabeler(BevConfig(), poses, cfg)
    poses.add(0.0, 0.0, 0.0, 0.0)
    labeler.add_frame(0.0)
    retired = []
    for k in range(1, 81):  # drives backwards, away from the view
        t = k * 0.1
        poses.add(t, -0.5 * t, 0.0, 0.0)
        if t >= WINDOW:
            retired += labeler.add_estimate(t - WINDOW, t, 0)
    assert retired == [] and not labeler.pending and labeler.stats["unlabeled"] == 1


def test_frames_taken_after_the_window_are_not_painted():
    poses = PoseHistory()
    labeler = FrameLabeler(BevConfig(), poses)
    for k in range(0, 101):
        poses.add(k * 0.1, k * 0.1, 0.0, 0.0)
    labeler.add_frame(9.0)
    labeler.add_estimate(4.0, 5.0, 0)
    assert labeler.pending[0].votes.sum() == 0


def test_footprint_cells_cover_the_rectangle():
    cfg = BevConfig()
    x0 = 5.0
    box, covered = footprint_cells(cfg, np.array([[x0, 0.0, 0.0]]), 1.30, 0.77)
    assert covered.sum() == pytest.approx((1.30 / cfg.resolution) * (0.77 / cfg.resolution), rel=0.15)
    rows = np.arange(cfg.rows)[box[0]][covered.any(axis=1)]
    xs = cfg.x_max - (rows + 0.5) * cfg.resolution
    assert xs.min() >= x0 - 0.65 and xs.max() <= x0 + 0.65
    # Turned by 90 degrees it spans 1.30 m across instead.
    _, turned = footprint_cells(cfg, np.array([[x0, 0.0, math.pi / 2]]), 1.30, 0.77)
    assert turned.any(axis=0).sum() == pytest.approx(1.30 / cfg.resolution, abs=1)
    assert footprint_cells(cfg, np.array([[0.0, 0.0, 0.0]]), 1.30, 0.77) is None  # under the vehicle: off the grid


def test_pose_history_interpolates_wraps_and_stays_bounded():
    h = PoseHistory(horizon=1.0, max_gap=2.0)
    h.add(0.0, 0.0, 0.0, math.pi - 0.1)
    h.add(1.0, 2.0, 0.0, -math.pi + 0.1)  # across +-pi: the short way round
    x, y, yaw = h.at(0.5)
    assert (x, y) == pytest.approx((1.0, 0.0))
    assert math.cos(yaw) == pytest.approx(-1.0)
    assert h.at(1.5) is None and h.at(-0.1) is None
    for k in range(2, 300):
        h.add(k * 0.01 + 1.0, 2.0, 0.0, 0.0)
    assert h.t_last - h.t_first <= 1.0 + 0.011
    assert not h.add(h.t_last, 2.0, 0.0, 0.0)  # repeated stamp
    h.add(0.5, 0.0, 0.0, 0.0)  # time went back: a new stream
    assert len(h) == 1 and h.resets == 1
    h.add(0.52, 0.03, 0.0, 0.0)
    h.add(0.54, 40.0, 0.0, 0.0)  # teleported: no path across the jump
    assert len(h) == 1 and h.resets == 2 and h.at(0.53) is None
    h.add(2.6, 40.5, 0.0, 0.0)  # 2.06 s without a pose (> max_gap): no path across the gap
    assert len(h) == 1 and h.resets == 3 and h.gaps == 1 and h.at(1.5) is None
    h.add(4.5, 41.0, 0.0, 0.0)  # 1.9 s: within this history's max_gap
    assert len(h) == 2 and h.gaps == 1 and h.at(3.55) == pytest.approx((40.75, 0.0, 0.0))
    assert PoseHistory().max_gap == 0.5
    dense = PoseHistory(max_gap=2.0)
    dense.add(0.0, 0.0, 0.0, 0.0)
    dense.add(1.0, 1.0, 0.0, 0.0)
    path = dense.between(0.25, 1.0, 0.04)
    assert path[0, 0] == pytest.approx(0.25) and path[-1, 0] == pytest.approx(1.0)
    assert np.diff(path[:, 0]).max() <= 0.04 + 1e-9
    # The 6-DoF part: z, roll and pitch interpolate with the rest (0 from a planar source).
    assert path.shape[1] == 6 and np.all(path[:, 3:] == 0)
    climb = PoseHistory()
    climb.add(0.0, 0.0, 0.0, 0.0, 0.17, 0.0, 0.0)
    climb.add(0.2, 0.2, 0.0, 0.0, 0.37, 0.02, -0.1)
    assert climb.at(0.1, full=True) == pytest.approx((0.1, 0.0, 0.0, 0.27, 0.01, -0.05))
    assert climb.at(0.1) == pytest.approx((0.1, 0.0, 0.0))
    assert climb.between(0.0, 0.2, 0.04)[:, 3] == pytest.approx(np.linspace(0.17, 0.37, 6))
    assert not climb.add(0.3, 0.3, 0.0, 0.0, float("nan"))


# -- labels along the camera's rays (6-DoF poses) ------------------------------------------

CAMERA = np.array([0.60, 0.0, 0.78])  # the front camera's origin in base_link (config/sensors.yaml)
GROUND_Z = -0.17
CAM_H = CAMERA[2] - GROUND_Z  # 0.95 m above the flat ground


def test_euler_angles_round_trip_through_the_rotation():
    roll, pitch, yaw = 0.1, -0.2, 2.5
    R = rotations(np.array([roll]), np.array([pitch]), np.array([yaw]))[0]
    w = 0.5 * math.sqrt(1 + np.trace(R))
    q = ((R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w)
    assert euler_of(*q) == pytest.approx((roll, pitch, yaw))
    assert R[:, 0] @ [0, 0, 1] == pytest.approx(-math.sin(pitch))  # REP 103: pitch > 0 tips the nose down


def test_level_footprints_at_the_frames_height_are_the_planar_ones():
    cfg = BevConfig()
    rng = np.random.default_rng(3)
    frame = (2.0, -1.0, 0.7)
    rays = FrameRays.of(cfg, (*frame, -GROUND_Z, 0.0, 0.0), CAMERA, GROUND_Z)
    for _ in range(20):
        k = 5
        local = np.stack([rng.uniform(2, 10, k), rng.uniform(-4, 4, k), rng.uniform(-3, 3, k)], 1)
        c, s = math.cos(frame[2]), math.sin(frame[2])
        poses = np.zeros((k, 6))
        poses[:, 0] = frame[0] + c * local[:, 0] - s * local[:, 1]
        poses[:, 1] = frame[1] + s * local[:, 0] + c * local[:, 1]
        poses[:, 2] = frame[2] + local[:, 2]
        poses[:, 3] = -GROUND_Z
        planar = footprint_cells(cfg, to_frame(frame, poses), 1.30, 0.77)
        seen = footprint_cells_seen(cfg, rays, poses, 1.30, 0.77)
        a, b = np.zeros((cfg.rows, cfg.cols), bool), np.zeros((cfg.rows, cfg.cols), bool)
        if planar is not None:
            a[planar[0]] = planar[1]
        if seen is not None:
            b[seen[0]] = seen[1]
        assert np.array_equal(a, b)


def test_a_footprint_on_a_plateau_shows_farther_out_and_wider():
    """Level frame on flat ground; the footprint 5 m ahead on a 0.3 m plateau. The camera sees
    the plateau's point x where its ray meets the flat ground at 0.6 + (x - 0.6) 0.95 / 0.65."""
    cfg = BevConfig()
    rays = FrameRays.of(cfg, (0.0, 0.0, 0.0, -GROUND_Z, 0.0, 0.0), CAMERA, GROUND_Z)
    box, covered = footprint_cells_seen(cfg, rays, np.array([[5.0, 0.0, 0.0, 0.3 - GROUND_Z, 0.0, 0.0]]), 1.30, 0.77)
    grid = np.zeros((cfg.rows, cfg.cols), bool)
    grid[box] = covered
    xs, ys = cfg.cell_centres()
    scale = CAM_H / (CAM_H - 0.3)
    x_lo, x_hi = CAMERA[0] + (5.0 - 0.65 - CAMERA[0]) * scale, CAMERA[0] + (5.0 + 0.65 - CAMERA[0]) * scale
    inside = (xs > x_lo) & (xs < x_hi) & (np.abs(ys) < 0.385 * scale)
    outside = (xs < x_lo - 0.05) | (xs > x_hi + 0.05) | (np.abs(ys) > 0.385 * scale + 0.05)
    assert grid[inside].all() and not grid[outside].any()
    assert x_lo == pytest.approx(6.08, abs=0.01)  # where the planar footprint ends (5.65 m) it has not begun


@pytest.mark.parametrize("camera_rays", [True, False])
def test_a_drive_up_a_slope_labels_the_border_where_the_camera_saw_it(camera_rays):
    """A frame taken on flat ground at the origin; from x = 3 m the ground climbs at 4 deg, and
    the border (low, then high) lies at x = 6 m on the slope, 0.21 m up. The flat BEV shows it
    where the camera's ray through it meets the flat ground: 7.53 m ahead, not 6."""
    cfg = BevConfig()
    slope, x0 = math.radians(4.0), 3.0
    poses = PoseHistory()
    labeler = FrameLabeler(cfg, poses, ProjectionConfig(camera_rays=camera_rays))
    out = []
    t = np.arange(0.0, 12.0 + WINDOW, 0.02)  # 1 m/s along +x
    next_estimate = WINDOW
    for tk in t:
        x = tk
        up = max(0.0, x - x0)
        pitch = -slope if x > x0 else 0.0  # nose up on the slope
        poses.add(tk, x, 0.0, 0.0, -GROUND_Z + up * math.tan(slope), 0.0, pitch)
        if tk == 0.0:
            out += labeler.add_frame(0.0, camera=(CAMERA, GROUND_Z))
        if tk >= next_estimate - 1e-9:
            label = 0 if tk - 0.5 * WINDOW < 6.0 else 2
            out += labeler.add_estimate(tk - WINDOW, tk, label, np.eye(3)[label])
            next_estimate += 1.0 / RATE
    out += labeler.flush()
    assert len(out) == 1
    mask = out[0].mask
    xs, ys = row_x(cfg), col_y(cfg)
    track = mask[:, np.abs(ys) < 0.2]
    z_border = (6.0 - x0) * math.tan(slope)
    shown = CAMERA[0] + (6.0 - CAMERA[0]) * CAM_H / (CAM_H - z_border) if camera_rays else 6.0
    assert shown == pytest.approx(7.53 if camera_rays else 6.0, abs=0.01)
    tol = 0.5 * (1.0 / RATE) * (shown / 6.0) + 0.1  # the estimates' spacing, stretched, and the slope's kink
    assert np.all(track[(xs < shown - tol) & (xs > 2.7)] == 0)
    beyond = track[(xs > shown + tol) & (xs < 8.9)]
    assert (beyond != IGNORE).mean() > 0.9 and np.all(beyond[beyond != IGNORE] == 2)
