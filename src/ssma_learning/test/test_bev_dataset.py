"""BEV dataset building: poses at frame stamps place the masks; spacing and saving."""

import math

import numpy as np
import pytest
from test_bev import BASE_HEIGHT, HEIGHT, WIDTH, camera
from test_bev_labels import BORDER_X, CAMERA, half_and_half, step_world

from ssma_learning.bev import BevConfig, BevProjector
from ssma_learning.bev_dataset import PoseTrack, build_bev_samples, load_bev_samples, save_bev_samples
from ssma_learning.bev_labels import IGNORE, WeakLabelConfig, weak_class_map


def test_drive_towards_a_border_moves_it_down_the_bev():
    K, T = camera()
    cfg = BevConfig()
    proj = BevProjector(K, T, (WIDTH, HEIGHT), cfg, ground_z=-BASE_HEIGHT)
    gt = half_and_half()
    weak = weak_class_map(gt, WeakLabelConfig(seed=1))
    t = np.linspace(0.0, 10.0, 101)
    track = PoseTrack(t, -12.0 + 1.0 * t, np.zeros_like(t), np.zeros_like(t))
    image = np.full((HEIGHT, WIDTH, 3), 128, np.uint8)
    frames = [(s, image) for s in np.arange(0.0, 12.0, 0.1)]  # past the track's end too
    samples = build_bev_samples(frames, track, proj, gt, weak, min_spacing=1.0)
    assert 9 <= len(samples.stamps) <= 11
    assert np.all(np.diff(samples.poses[:, 0]) >= 1.0 - 1e-9)
    xs, _ = cfg.cell_centres()
    for full, pose, valid in zip(samples.full, samples.poses, samples.valid, strict=True):
        map_x = pose[0] + xs
        seen = valid & (np.abs(map_x) > 0.3)
        assert np.all(full[seen] == np.where(map_x[seen] < 0, 0, 2))
        assert np.all(full[~valid] == IGNORE)
    labeled = samples.weak != IGNORE
    agree = np.mean(samples.weak[labeled] == samples.full[labeled])
    assert agree > 0.85
    assert labeled.sum() < (samples.full != IGNORE).sum()


def test_frames_in_a_gap_of_the_odometry_or_across_a_teleport_get_no_pose():
    """The recorder dropped the odometry from 3 s to 6 s while the vehicle turned round a
    corner, and the driver teleported it at 8 s: a straight line across either would place
    frames where the vehicle never was. Those frames are dropped and counted; the others
    keep their interpolated poses."""
    t = np.round(np.concatenate([np.arange(0, 150), np.arange(300, 500)]) * 0.02, 6)
    x = np.where(t < 4.5, t, 4.5)  # east to (3, 0) ... then north from (4.5, 1.5)
    y = np.where(t < 4.5, 0.0, t - 4.5)
    x = np.where(t >= 8.0, x + 30.0, x)  # teleported 30 m east at 8 s
    track = PoseTrack(t, x, y, np.zeros_like(t))
    assert track.at(1.01) == pytest.approx((1.01, 0.0, 0.0))
    assert track.at(7.0) == pytest.approx((4.5, 2.5, 0.0))
    assert track.at(3.5) is None and track.at(5.9) is None  # inside the gap
    assert track.at(7.99) is None  # between the last pose before the teleport and the first after
    assert track.at(8.0) == pytest.approx((34.5, 3.5, 0.0))
    assert track.gaps() == (1, pytest.approx(3.02))
    assert PoseTrack(t, x, y, np.zeros_like(t), max_gap=5.0).at(4.5) == pytest.approx((3.745, 0.755, 0.0), abs=0.002)

    K, T = camera()
    proj = BevProjector(K, T, (WIDTH, HEIGHT), BevConfig(), ground_z=-BASE_HEIGHT)
    gt = half_and_half()
    image = np.full((HEIGHT, WIDTH, 3), 128, np.uint8)
    frames = [(s, image) for s in np.arange(0.05, 10.0, 0.1)]
    stats = {}
    samples = build_bev_samples(frames, track, proj, gt, gt, stats=stats)
    in_gap = [s for s, _ in frames if 2.98 < s < 6.0 or 7.98 < s < 8.0]
    assert stats["frames_without_pose"] == len(in_gap) == 30
    before = samples.stamps < 7.9  # after the teleport the vehicle is off this small map
    assert np.allclose(samples.stamps[before], [s for s, _ in frames if s < 7.9 and s not in in_gap])


def test_the_6dof_pose_interpolates_and_shares_the_gaps_of_the_planar_one():
    t = np.round(np.concatenate([np.arange(0, 51), np.arange(100, 151)]) * 0.02, 6)  # a gap 1 -> 2 s
    pitch = np.radians(10.0) * t  # nose down, 10 deg/s
    quat = np.stack([np.zeros_like(t), np.sin(pitch / 2), np.zeros_like(t), np.cos(pitch / 2)], 1)
    quat[1::2] *= -1  # q and -q are one rotation: interpolation must not pass through zero
    track = PoseTrack(t, t.copy(), np.zeros_like(t), np.zeros_like(t), z=0.5 * t, quat=quat)
    m = track.matrix_at(0.51)
    assert m[:3, 3] == pytest.approx((0.51, 0.0, 0.255))
    assert math.degrees(math.atan2(m[0, 2], m[0, 0])) == pytest.approx(5.1, abs=1e-3)  # pitch
    assert np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3))
    assert track.matrix_at(0.0)[:3, 3] == pytest.approx((0.0, 0.0, 0.0))
    assert track.matrix_at(1.5) is None and track.at(1.5) is None  # in the gap
    assert PoseTrack(t, t, np.zeros_like(t), np.zeros_like(t)).matrix_at(0.5) is None  # planar only


def test_masks_follow_the_camera_rays_onto_the_terrain_heights():
    """Level on the flat part, facing a 0.3 m plateau whose border lies at 6 m: the camera
    sees the border 8.49 m ahead (test_bev_labels), where the cast masks put it."""
    K, T = camera()
    assert np.allclose(T[:3, 3], CAMERA)
    cfg = BevConfig()
    proj = BevProjector(K, T, (WIDTH, HEIGHT), cfg, ground_z=-BASE_HEIGHT)
    terrain, gt = step_world()
    t = np.linspace(0.0, 1.0, 51)
    level = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
    zero = np.zeros_like(t)
    track = PoseTrack(t, zero, zero, zero, z=zero + BASE_HEIGHT, quat=level)
    frames = [(0.5, np.full((HEIGHT, WIDTH, 3), 128, np.uint8))]
    cast = build_bev_samples(frames, track, proj, gt, gt, terrain=terrain)
    planar = build_bev_samples(frames, track, proj, gt, gt)
    xs, _ = cfg.cell_centres()
    valid = cast.valid[0]
    shown_at = CAMERA[0] + (BORDER_X - CAMERA[0]) * 0.95 / 0.65
    assert np.all(cast.full[0][valid & (xs < shown_at - 0.1)] == 0)
    assert np.all(cast.full[0][valid & (xs > shown_at + 0.1)] == 2)
    assert np.array_equal(cast.weak, cast.full)  # the same cells, looked up in the same map here
    assert np.all(planar.full[0][valid & (xs > BORDER_X + 0.1)] == 2)
    with pytest.raises(ValueError, match="z and orientation"):
        build_bev_samples(frames, PoseTrack(t, zero, zero, zero), proj, gt, gt, terrain=terrain)


def test_save_and_load_round_trip(tmp_path):
    K, T = camera()
    proj = BevProjector(K, T, (WIDTH, HEIGHT), BevConfig(), ground_z=-BASE_HEIGHT)
    gt = half_and_half()
    t = np.array([0.0, 1.0])
    track = PoseTrack(t, np.array([-3.0, -2.0]), np.zeros(2), np.zeros(2), max_gap=2.0)
    samples = build_bev_samples([(0.5, np.full((HEIGHT, WIDTH, 3), 7, np.uint8))], track, proj, gt, gt)
    path = save_bev_samples(samples, tmp_path / "bev" / "run.npz", {"world_seed": 3})
    back = load_bev_samples(path)
    assert np.array_equal(back.full, samples.full) and np.array_equal(back.images, samples.images)
    assert (tmp_path / "bev" / "run.json").read_text().count('"samples": 1') == 1
