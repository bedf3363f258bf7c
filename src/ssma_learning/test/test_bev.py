"""BevProjector: a ground pattern rendered through a known camera lands on its metric BEV cells."""

import math

import cv2
import numpy as np
import pytest

from ssma_learning.bev import BevConfig, BevProjector

WIDTH, HEIGHT, HFOV = 320, 240, math.radians(60.0)
BASE_HEIGHT = 0.17  # base_link above flat ground (the TRACER X's wheel radius)


def camera():
    """The simulator's front camera (config/sensors.yaml): K and camera_optical_frame in base_link."""
    fx = 0.5 * WIDTH / math.tan(0.5 * HFOV)
    K = np.array([[fx, 0, WIDTH / 2], [0, fx, HEIGHT / 2], [0, 0, 1.0]])
    mount = np.array([0.60, 0.0, 0.78])
    pitch = math.atan2(BASE_HEIGHT + mount[2], 0.65 - mount[0] + 2.0) - math.atan(0.5 * HEIGHT / fx)
    c, s = math.cos(pitch), math.sin(pitch)
    R_pitch = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # about +y: x tips down
    R_link_optical = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)  # columns: optical axes
    T = np.eye(4)
    T[:3, :3] = R_pitch @ R_link_optical
    T[:3, 3] = mount
    return K, T


def render_ground(K, T, slope, pattern, supersample=4):
    """Ray-casts every (sub)pixel onto the ground plane z = -BASE_HEIGHT + slope * (x - X0)
    and shades it with pattern(x, y); supersampled, then averaged down to the camera's size."""
    w, h = WIDTH * supersample, HEIGHT * supersample
    u, v = np.meshgrid((np.arange(w) + 0.5) / supersample - 0.5, (np.arange(h) + 0.5) / supersample - 0.5)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1) @ T[:3, :3].T
    o = T[:3, 3]
    # o + lam * r on the plane: o_z + lam r_z = -H + slope (o_x + lam r_x - X0)
    denom = rays[..., 2] - slope * rays[..., 0]
    lam = (-BASE_HEIGHT + slope * (o[0] - X0) - o[2]) / np.where(np.abs(denom) > 1e-9, denom, 1e-9)
    hit = lam > 0
    x, y = o[0] + lam * rays[..., 0], o[1] + lam * rays[..., 1]
    img = np.where(hit, pattern(x, y), 40.0)
    img = cv2.resize(img.astype(np.float32), (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    return np.repeat(img[..., None], 3, axis=2).astype(np.uint8)


def plane(slope):
    return lambda x, y: -BASE_HEIGHT + slope * (np.asarray(x) - X0)


X0 = 2.65
DOTS = [(3.6, 0.0), (4.5, 1.0), (5.5, -1.2), (6.5, 0.6), (7.5, -0.3)]


def dots(x, y):
    out = np.full(np.shape(x), 90.0)
    for dx, dy in DOTS:
        out = np.where((x - dx) ** 2 + (y - dy) ** 2 < 0.25**2, 250.0, out)
    return out


def blob_centroids(bev, valid):
    mask = ((bev[..., 0] > 170) & valid).astype(np.uint8)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask)
    return [centroids[i][::-1] for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= 4]  # (row, col)


def expect_dots_in_place(bev, valid, config, tolerance_px=1.0):
    found = blob_centroids(bev, valid)
    assert len(found) == len(DOTS), f"found {len(found)} blobs"
    for dx, dy in DOTS:
        r, c = config.cell_of(dx, dy)
        err = min(math.hypot(f[0] - r, f[1] - c) for f in found)
        assert err <= tolerance_px, f"dot at ({dx}, {dy}) m is {err:.2f} BEV px off"


def test_flat_ground_pattern_projects_to_its_metric_cells():
    K, T = camera()
    config = BevConfig()
    image = render_ground(K, T, 0.0, dots)
    bev, valid = BevProjector(K, T, (WIDTH, HEIGHT), config, ground_z=-BASE_HEIGHT).project(image)
    assert bev.shape == (config.rows, config.cols, 3) and valid.shape == (config.rows, config.cols)
    expect_dots_in_place(bev, valid, config)


def test_paper_size_grid_also_in_place():
    K, T = camera()
    config = BevConfig(length=10.0, width=10.0, resolution=0.02)  # the paper's 500 x 500 px
    assert (config.rows, config.cols) == (500, 500)
    image = render_ground(K, T, 0.0, dots)
    bev, valid = BevProjector(K, T, (WIDTH, HEIGHT), config, ground_z=-BASE_HEIGHT).project(image)
    # One BEV pixel is 2 cm here, far finer than a camera pixel at 7 m: allow 4 cm.
    expect_dots_in_place(bev, valid, config, tolerance_px=2.0)


def test_sloped_ground_needs_its_heights():
    K, T = camera()
    config = BevConfig()
    slope = math.tan(math.radians(8.0))
    image = render_ground(K, T, slope, dots)
    proj = BevProjector(K, T, (WIDTH, HEIGHT), config, ground_z=-BASE_HEIGHT)
    xs, ys = config.cell_centres()
    bev, valid = proj.project(image, heights=plane(slope)(xs, ys))
    expect_dots_in_place(bev, valid, config)
    flat_bev, flat_valid = proj.project(image)
    with pytest.raises(AssertionError):
        expect_dots_in_place(flat_bev, flat_valid, config)


def test_outside_the_view_is_invalid_not_black():
    K, T = camera()
    config = BevConfig()
    proj = BevProjector(K, T, (WIDTH, HEIGHT), config, ground_z=-BASE_HEIGHT)
    u, v, valid = proj.pixel_of_cells()
    r, c = (int(round(a)) for a in config.cell_of(6.0, 0.0))
    assert valid[r, c]
    # The two middle columns straddle the optical axis symmetrically.
    mid = config.cols // 2
    assert abs(u[r, mid - 1] + u[r, mid] - 2 * K[0, 2]) < 1e-3
    # 3 m ahead the 60 deg view is ~2.8 m wide: 4 m to the side is outside.
    r, c = (int(round(a)) for a in config.cell_of(3.0, 4.0))
    assert not valid[r, c]
    # The nearest row starts where the view starts (2 m ahead of the bumper): its centre is seen.
    assert valid[-1, config.cols // 2]
    assert 0.05 < valid.mean() < 0.9
    image = np.full((HEIGHT, WIDTH, 3), 200, np.uint8)
    bev, mask = proj.project(image)
    assert np.all(bev[mask] == 200) and np.all(bev[~mask] == 0)


def test_wrong_image_size_is_refused():
    K, T = camera()
    proj = BevProjector(K, T, (WIDTH, HEIGHT))
    with pytest.raises(ValueError, match="expects"):
        proj.project(np.zeros((100, 100, 3), np.uint8))
