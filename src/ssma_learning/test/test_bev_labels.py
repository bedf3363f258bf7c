"""BEV masks from ground truth: full masks on the right cells, weak masks coarse but right."""

import cv2
import numpy as np
import pytest
import yaml

from ssma_learning.bev import BevConfig
from ssma_learning.bev_labels import IGNORE, GroundTruthMap, WeakLabelConfig, full_mask, weak_class_map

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
