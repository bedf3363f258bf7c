"""Labels for bird's-eye views from the simulator's ground truth. ROS-free.

- ``GroundTruthMap`` reads a run's ``ground_truth/`` (terrain_class.png + terrain.yaml,
  written by ssma_sim) and looks classes up at map-frame points.
- ``full_mask`` labels every valid BEV cell with the class under it: the paper's
  densely annotated validation set.
- ``weak_class_map`` makes the coarse annotation the paper describes ("labeled without
  much consideration about borders and precision", Fig. 14), once per world, the way a
  person would draw it over the map: the class grid is cut into blocks of ``block`` m,
  each block takes its majority class (borders become staircases up to a block off),
  the drawing is shifted by a random offset of up to ``max_shift`` m (a careless hand),
  a band of ``gap`` m along every border of the drawing is left unlabeled, and a
  fraction ``drop`` of the blocks, in patches of about four blocks a side, is left out
  entirely (regions nobody annotated). BEV
  weak masks are then looked up in that map like the full ones.

Masks use 0 low, 1 medium, 2 high and ``IGNORE`` (255) for unlabeled, invalid or
obstacle cells.
"""

from __future__ import annotations

import dataclasses
import pathlib

import cv2
import numpy as np
import yaml

from ssma_learning.bev import BevConfig

IGNORE = 255
OBSTACLE = 100


@dataclasses.dataclass(frozen=True)
class GroundTruthMap:
    """A class grid in the map frame: ``classes[iy, ix]`` at (origin_x + ix res, origin_y + iy res)."""

    classes: np.ndarray  #: (ny, nx) uint8: 0, 1, 2, 100 obstacle, IGNORE unlabeled
    origin_x: float
    origin_y: float
    resolution: float

    @classmethod
    def load(cls, directory: str | pathlib.Path) -> GroundTruthMap:
        directory = pathlib.Path(directory)
        meta_path = directory / "terrain.yaml"
        try:
            meta = yaml.safe_load(meta_path.read_text())
            image = cv2.imread(str(directory / meta["class_image"]), cv2.IMREAD_UNCHANGED)
        except (OSError, KeyError, TypeError, yaml.YAMLError) as err:
            raise ValueError(f"{meta_path}: not a ground-truth description ({err})") from err
        if image is None or image.shape != (int(meta["height"]), int(meta["width"])):
            raise ValueError(f"{directory}: class image missing or not {meta['width']}x{meta['height']}")
        # The PNG's top row is the largest y (map_server layout): flip to row = iy.
        return cls(
            np.ascontiguousarray(image[::-1]),
            float(meta["origin_x"]),
            float(meta["origin_y"]),
            float(meta["resolution"]),
        )

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Class at map points (nearest cell); IGNORE outside the grid."""
        ix = np.rint((np.asarray(x) - self.origin_x) / self.resolution).astype(np.int64)
        iy = np.rint((np.asarray(y) - self.origin_y) / self.resolution).astype(np.int64)
        ny, nx = self.classes.shape
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        out = np.full(ix.shape, IGNORE, dtype=np.uint8)
        out[inside] = self.classes[iy[inside], ix[inside]]
        return out


def bev_cells_in_map(config: BevConfig, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Map-frame (x, y) of every BEV cell centre for the vehicle at (x, y, yaw)."""
    bx, by = config.cell_centres()
    c, s = np.cos(yaw), np.sin(yaw)
    return x + c * bx - s * by, y + s * bx + c * by


def full_mask(
    gt: GroundTruthMap, config: BevConfig, pose: tuple[float, float, float], valid: np.ndarray | None = None
) -> np.ndarray:
    """Class per BEV cell (rows, cols) uint8 for the vehicle at pose (x, y, yaw); obstacles,
    cells off the grid and cells outside ``valid`` (the camera's view) are IGNORE."""
    mx, my = bev_cells_in_map(config, *pose)
    mask = gt.lookup(mx, my)
    mask[mask == OBSTACLE] = IGNORE
    if valid is not None:
        mask[~valid] = IGNORE
    return mask


@dataclasses.dataclass(frozen=True)
class WeakLabelConfig:
    """How coarse the weak annotation is (see the module docstring)."""

    block: float = 2.0  #: m, the size of the blocks the annotator paints
    max_shift: float = 0.75  #: m, largest offset of the whole drawing
    gap: float = 0.5  #: m of unlabeled band along every border of the drawing
    drop: float = 0.15  #: fraction of blocks left unlabeled, in contiguous patches
    seed: int = 0


def weak_class_map(gt: GroundTruthMap, config: WeakLabelConfig | None = None) -> GroundTruthMap:
    """The coarse, shifted, gappy annotation of a ground-truth map (same grid)."""
    config = config or WeakLabelConfig()
    rng = np.random.default_rng(config.seed)
    classes = gt.classes
    ny, nx = classes.shape
    b = max(1, int(round(config.block / gt.resolution)))
    by, bx = -(-ny // b), -(-nx // b)
    padded = np.full((by * b, bx * b), IGNORE, np.uint8)
    padded[:ny, :nx] = classes
    blocks = padded.reshape(by, b, bx, b).transpose(0, 2, 1, 3).reshape(by, bx, b * b)
    counts = np.stack([(blocks == k).sum(axis=2) for k in range(3)], axis=-1)
    painted = np.where(counts.max(axis=2) > 0, counts.argmax(axis=2), IGNORE).astype(np.uint8)
    if config.drop > 0:
        # Whole regions go unannotated, not scattered blocks: threshold a smooth random field.
        coarse_field = rng.random((max(2, by // 4 + 2), max(2, bx // 4 + 2))).astype(np.float32)
        field = cv2.resize(coarse_field, (bx, by), interpolation=cv2.INTER_LINEAR)
        painted[field < np.quantile(field, config.drop)] = IGNORE
    coarse = np.repeat(np.repeat(painted, b, axis=0), b, axis=1)[:ny, :nx]
    # A careless hand: the whole drawing is offset.
    sx, sy = (int(round(v / gt.resolution)) for v in rng.uniform(-config.max_shift, config.max_shift, 2))
    shifted = np.full_like(coarse, IGNORE)
    src = coarse[max(0, -sy) : ny - max(0, sy), max(0, -sx) : nx - max(0, sx)]
    shifted[max(0, sy) : max(0, sy) + src.shape[0], max(0, sx) : max(0, sx) + src.shape[1]] = src
    # Unlabeled bands along the drawing's borders: cells whose neighbourhood holds two classes.
    g = max(1, int(round(config.gap / gt.resolution)))
    kernel = np.ones((2 * g + 1, 2 * g + 1), np.uint8)
    labeled = shifted != IGNORE
    lo = cv2.erode(np.where(labeled, shifted, 255).astype(np.uint8), kernel)  # min class around
    hi = cv2.dilate(np.where(labeled, shifted, 0).astype(np.uint8), kernel)  # max class around
    border = labeled & (lo != hi)
    weak = shifted.copy()
    weak[border] = IGNORE
    return GroundTruthMap(weak, gt.origin_x, gt.origin_y, gt.resolution)
