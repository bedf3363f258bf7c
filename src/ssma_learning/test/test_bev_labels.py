"""BEV masks from ground truth: full masks on the right cells, weak masks coarse but right;
camera rays cast onto the terrain's heights under a tilted vehicle."""

import math

import cv2
import numpy as np
import pytest
import yaml

from ssma_learning.bev import BevConfig
from ssma_learning.bev_labels import (
    IGNORE,
    GroundTruthMap,
    TerrainHeights,
    WeakLabelConfig,
    cells_on_terrain,
    full_mask,
    weak_class_map,
)

RES = 0.25


def half_and_half(obstacle_at=None):
    """40 m x 40 m centred on 0: low where x < 0, high where x >= 0."""
    n = 161
    origin = -20.0
    x = origin + np.arange(n) * RES
    classes = np.where(x[None, :] < 0, 0, 2).repeat(n, axis=0).astype(np.uint8)
    if obstacle_at is not None:
        ix, iy = (int(round((v - origin) / RES)) for v in obstacle_at)
        classes[iy - 2 : iy + 3, ix - 2 : ix + 3] = 100
    return GroundTruthMap(classes, origin, origin, RES)


def test_full_mask_rows_follow_the_border_ahead():
    gt = half_and_half()
    cfg = BevConfig()
    mask = full_mask(gt, cfg, (-5.0, 0.0, 0.0))  # facing +x, the border 5 m ahead
    xs, _ = cfg.cell_centres()
    ahead = xs - 5.0  # map x of each row
    assert np.all(mask[ahead < -RES] == 0)
    assert np.all(mask[ahead > RES] == 2)


def test_full_mask_turns_with_the_vehicle():
    gt = half_and_half()
    cfg = BevConfig()
    mask = full_mask(gt, cfg, (0.0, -8.0, np.pi / 2))  # facing +y: map -x is on its left
    _, ys = cfg.cell_centres()
    assert np.all(mask[ys > RES] == 0)  # left columns
    assert np.all(mask[ys < -RES] == 2)


def test_obstacles_and_invalid_cells_are_ignored():
    gt = half_and_half(obstacle_at=(5.0, 0.0))
    cfg = BevConfig()
    valid = np.ones((cfg.rows, cfg.cols), bool)
    valid[:, :10] = False
    mask = full_mask(gt, cfg, (0.0, 0.0, 0.0), valid)
    r, c = (int(round(v)) for v in cfg.cell_of(5.0, 0.0))
    assert mask[r, c] == IGNORE
    assert np.all(mask[:, :10] == IGNORE)
    assert np.sum(mask == IGNORE) < 0.2 * mask.size


def test_weak_map_is_coarse_shifted_gappy_but_right_away_from_borders():
    gt = half_and_half()
    cfg = WeakLabelConfig(block=2.0, max_shift=0.75, gap=0.5, drop=0.15, seed=3)
    weak = weak_class_map(gt, cfg)
    labeled = weak.classes != IGNORE
    assert 0.5 < labeled.mean() < 0.95
    x = gt.origin_x + np.arange(gt.classes.shape[1]) * RES
    far = np.abs(x)[None, :].repeat(gt.classes.shape[0], axis=0) > cfg.block + cfg.max_shift + RES
    assert np.all(weak.classes[labeled & far] == gt.classes[labeled & far])
    # No labeled cell touches a cell of the other class within the gap.
    low, high = weak.classes == 0, weak.classes == 2
    k = np.ones((3, 3), np.uint8)
    assert not np.any(cv2.dilate(low.astype(np.uint8), k).astype(bool) & high)
    # Seeded: the same seed, the same drawing; another seed, another one.
    assert np.array_equal(weak.classes, weak_class_map(gt, cfg).classes)
    other = weak_class_map(gt, WeakLabelConfig(seed=4))
    assert not np.array_equal(weak.classes, other.classes)


def test_load_reads_ssma_sim_ground_truth_layout(tmp_path):
    gt = half_and_half(obstacle_at=(3.0, -4.0))
    cv2.imwrite(str(tmp_path / "terrain_class.png"), gt.classes[::-1])  # top row = largest y
    ny, nx = gt.classes.shape
    (tmp_path / "terrain.yaml").write_text(
        yaml.safe_dump(
            {
                "resolution": RES,
                "origin_x": gt.origin_x,
                "origin_y": gt.origin_y,
                "width": nx,
                "height": ny,
                "class_image": "terrain_class.png",
            }
        )
    )
    loaded = GroundTruthMap.load(tmp_path)
    assert np.array_equal(loaded.classes, gt.classes)
    assert loaded.lookup(np.array([3.0]), np.array([-4.0]))[0] == 100
    assert loaded.lookup(np.array([-10.0]), np.array([7.0]))[0] == 0
    assert loaded.lookup(np.array([100.0]), np.array([0.0]))[0] == IGNORE
    (tmp_path / "terrain.yaml").write_text("not: [valid")
    with pytest.raises(ValueError, match="terrain.yaml"):
        GroundTruthMap.load(tmp_path)


# -- camera rays onto the terrain ---------------------------------------------------------

CAMERA = np.array([0.60, 0.0, 0.78])  # the front camera's origin in base_link (config/sensors.yaml)
GROUND_Z = -0.17  # flat ground in base_link: base_link at axle height
STEP_X, STEP_H = 4.0, 0.3  # a 0.3 m high plateau from map x = 4 m on
BORDER_X = 6.0  # low before, high after, on the plateau


def step_world():
    """Heights at 5 cm: 0 for x < STEP_X, STEP_H beyond; classes low / high at BORDER_X."""
    res, origin, n = 0.05, -10.0, 601
    x = origin + np.arange(n) * res
    heights = np.where(x[None, :] < STEP_X, 0.0, STEP_H).repeat(n, axis=0).astype(np.float32)
    classes = np.where(x[None, :] < BORDER_X, 0, 2).repeat(n, axis=0).astype(np.uint8)
    return TerrainHeights(heights, origin, origin, res), GroundTruthMap(classes, origin, origin, res)


def pose_matrix(x, y, z, roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    m = np.eye(4)
    m[:3, :3] = (
        np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    )
    m[:3, 3] = (x, y, z)
    return m


def first_hit_on_the_step(pose, config):
    """Exact first crossing of each cell's ray with the step terrain (the plane z = 0, the
    face x = STEP_X, the plateau z = STEP_H), solved in closed form."""
    bx, by = config.cell_centres()
    o = pose[:3, :3] @ CAMERA + pose[:3, 3]
    p = np.stack([bx, by, np.full(bx.shape, GROUND_Z)], -1) @ pose[:3, :3].T + pose[:3, 3]
    d = p - o
    s_ground = -o[2] / d[..., 2]
    s_face = (STEP_X - o[0]) / d[..., 0]
    z_face = o[2] + s_face * d[..., 2]
    s_top = (STEP_H - o[2]) / d[..., 2]
    ground_first = o[0] + s_ground * d[..., 0] < STEP_X
    s = np.where(ground_first, s_ground, np.where(z_face <= STEP_H, s_face, s_top))
    return o[0] + s * d[..., 0], o[1] + s * d[..., 1], s


def test_rays_of_a_level_camera_meet_a_plateau_nearer_than_the_flat_ground():
    terrain, gt = step_world()
    cfg = BevConfig()
    pose = pose_matrix(0.0, 0.0, -GROUND_Z, 0.0, 0.0, 0.0)  # on the flat part, facing the step
    mx, my = cells_on_terrain(cfg, pose, CAMERA, terrain, GROUND_Z)
    bx, by = cfg.cell_centres()
    cam_h = CAMERA[2] - GROUND_Z  # 0.95 m above the flat ground
    before = bx < STEP_X - 0.1  # cells whose flat point lies before the step: the same point
    assert np.allclose(mx[before], bx[before], atol=0.01) and np.allclose(my[before], by[before], atol=0.01)
    # Rays through flat points up to ~5.57 m hit the step's face, beyond it the plateau at
    # (cam_h - STEP_H) / cam_h of the horizontal distance from the camera.
    face = (bx > STEP_X + 0.1) & (bx < 5.45)
    assert np.allclose(mx[face], STEP_X, atol=0.06)
    top = bx > 5.7
    shrink = (cam_h - STEP_H) / cam_h
    assert np.allclose(mx[top], CAMERA[0] + (bx[top] - CAMERA[0]) * shrink, atol=0.01)
    assert np.allclose(my[top], by[top] * shrink, atol=0.01)
    # So the border at 6 m on the plateau shows 8.49 m ahead in the flat BEV; the planar mask has it at 6 m.
    shown_at = CAMERA[0] + (BORDER_X - CAMERA[0]) / shrink
    cast = full_mask(gt, cfg, (0.0, 0.0, 0.0), cells=(mx, my))
    planar = full_mask(gt, cfg, (0.0, 0.0, 0.0))
    assert np.all(cast[bx < shown_at - 0.1] == 0) and np.all(cast[bx > shown_at + 0.1] == 2)
    assert np.all(planar[bx < BORDER_X - 0.1] == 0) and np.all(planar[bx > BORDER_X + 0.1] == 2)


@pytest.mark.parametrize("roll, pitch", [(4.0, -3.0), (-6.0, 5.0)])
def test_rays_of_a_tilted_camera_meet_the_step_where_the_closed_form_says(roll, pitch):
    terrain, gt = step_world()
    cfg = BevConfig()
    pose = pose_matrix(-1.0, 0.5, -GROUND_Z + 0.05, math.radians(roll), math.radians(pitch), math.radians(20))
    mx, my = cells_on_terrain(cfg, pose, CAMERA, terrain, GROUND_Z)
    rx, ry, rs = first_hit_on_the_step(pose, cfg)
    # The cast looks as far as 2.5 times the flat point (beyond: NaN, unlabeled).
    far = rs > 2.5
    assert np.all(np.isnan(mx[far])) and not np.any(np.isnan(mx[~far]))
    rx[far], ry[far] = np.nan, np.nan
    err = np.hypot(mx - rx, my - ry)
    # The grid makes the face a 5 cm ramp from x = 3.95 m: rays meeting the face or the
    # ground just before it meet the ramp's foot, as far as 10 cm along the ray.
    edge = np.abs(rx - STEP_X) < 0.1
    assert 0.01 < edge.mean() < 0.5
    assert err[~far & ~edge].max() < 0.01 and err[edge].max() < 0.12
    cast = full_mask(gt, cfg, (-1.0, 0.5, math.radians(20)), cells=(mx, my))
    planar = full_mask(gt, cfg, (-1.0, 0.5, math.radians(20)))
    truth = gt.lookup(rx, ry)
    assert np.mean(cast == truth) > 0.995
    assert np.mean(planar != truth) > 0.1  # what the flat lookup gets wrong on this pose


def test_rays_that_meet_no_terrain_label_nothing():
    terrain, gt = step_world()
    pit = TerrainHeights(terrain.heights - 10.0, terrain.origin_x, terrain.origin_y, terrain.resolution)
    cfg = BevConfig()
    mx, my = cells_on_terrain(cfg, pose_matrix(0.0, 0.0, -GROUND_Z, 0, 0, 0), CAMERA, pit, GROUND_Z)
    assert np.all(np.isnan(mx)) and np.all(np.isnan(my))
    assert np.all(full_mask(gt, cfg, (0.0, 0.0, 0.0), cells=(mx, my)) == IGNORE)


def test_terrain_heights_read_ssma_sim_layout_bilinearly(tmp_path):
    heights = np.array([[0.0, 0.5, 1.0], [2.0, 2.5, 3.0]], np.float32)  # heights[iy, ix]
    offset, scale = -1.0, 0.001
    image = np.rint((heights - offset) / scale).astype(np.uint16)[::-1]  # top row = largest y
    cv2.imwrite(str(tmp_path / "terrain_height.png"), image)
    meta = {"resolution": 0.5, "origin_x": 10.0, "origin_y": -2.0, "width": 3, "height": 2}
    (tmp_path / "terrain.yaml").write_text(yaml.safe_dump(meta))
    assert TerrainHeights.load(tmp_path) is None  # a world written before the heights
    meta.update(height_image="terrain_height.png", height_offset=offset, height_scale=scale)
    (tmp_path / "terrain.yaml").write_text(yaml.safe_dump(meta))
    t = TerrainHeights.load(tmp_path)
    assert np.allclose(t.heights, heights, atol=1e-4)
    x = np.array([10.0, 10.5, 10.25, 10.75, 9.0, 20.0])
    y = np.array([-2.0, -1.5, -1.75, -2.0, -2.0, -1.5])
    assert np.allclose(t.at(x, y), [0.0, 2.5, 1.25, 0.75, 0.0, 3.0], atol=0.02)
    meta["width"] = 4
    (tmp_path / "terrain.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(ValueError, match="16-bit 4x2"):
        TerrainHeights.load(tmp_path)
