"""Labels for bird's-eye views from the simulator's ground truth. ROS-free.

- ``GroundTruthMap`` reads a run's ``ground_truth/`` (terrain_class.png + terrain.yaml,
  written by ssma_sim) and looks classes up at map-frame points.
- ``full_mask`` labels every valid BEV cell with the class under it: the paper's
  densely annotated validation set.
- ``TerrainHeights`` reads the world's heightfield (terrain_height.png, when the world
  has one) and ``cells_on_terrain`` casts each BEV cell's camera ray onto it: the BEV
  image is warped as if the ground were flat in base_link, so on a tilted vehicle or
  before a hill the pixel a cell shows looks at a different place of the world than the
  cell's flat point. The mask takes the class where the ray really meets the terrain.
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
        """Class at map points (nearest cell); IGNORE outside the grid and at NaN points."""
        fx = np.rint((np.asarray(x, float) - self.origin_x) / self.resolution)
        fy = np.rint((np.asarray(y, float) - self.origin_y) / self.resolution)
        finite = np.isfinite(fx) & np.isfinite(fy)
        ix = np.where(finite, fx, -1).astype(np.int64)
        iy = np.where(finite, fy, -1).astype(np.int64)
        ny, nx = self.classes.shape
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        out = np.full(ix.shape, IGNORE, dtype=np.uint8)
        out[inside] = self.classes[iy[inside], ix[inside]]
        return out


@dataclasses.dataclass(frozen=True)
class TerrainHeights:
    """The terrain's height grid in the map frame: ``heights[iy, ix]`` (m) at (origin_x + ix res,
    origin_y + iy res), the class grid's layout (ssma_sim writes both)."""

    heights: np.ndarray  #: (ny, nx) float32, m
    origin_x: float
    origin_y: float
    resolution: float

    @classmethod
    def load(cls, directory: str | pathlib.Path) -> TerrainHeights | None:
        """The heights of a run's ``ground_truth/``, or None for a world written before the
        simulator saved them (terrain.yaml without ``height_image``)."""
        directory = pathlib.Path(directory)
        meta_path = directory / "terrain.yaml"
        try:
            meta = yaml.safe_load(meta_path.read_text())
        except (OSError, yaml.YAMLError) as err:
            raise ValueError(f"{meta_path}: not a ground-truth description ({err})") from err
        if not isinstance(meta, dict) or "height_image" not in meta:
            return None
        try:
            scale, offset = float(meta["height_scale"]), float(meta["height_offset"])
            shape = (int(meta["height"]), int(meta["width"]))
            image = cv2.imread(str(directory / meta["height_image"]), cv2.IMREAD_UNCHANGED)
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{meta_path}: height_image without a valid {err}") from err
        if image is None or image.shape != shape or image.dtype != np.uint16:
            raise ValueError(f"{directory}: height image missing or not a 16-bit {shape[1]}x{shape[0]} image")
        heights = (image[::-1].astype(np.float32) * np.float32(scale) + np.float32(offset)).copy()
        return cls(heights, float(meta["origin_x"]), float(meta["origin_y"]), float(meta["resolution"]))

    def at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear height (float32) at map points; the border's height beyond the grid."""
        x, y = np.asarray(x), np.asarray(y)
        fx = ((x - self.origin_x) / self.resolution).astype(np.float32).reshape(1, -1)
        fy = ((y - self.origin_y) / self.resolution).astype(np.float32).reshape(1, -1)
        out = np.empty(fx.shape, np.float32)
        step = 16384  # cv2.remap's maps must stay below 32767 a side
        for a in range(0, fx.shape[1], step):
            out[:, a : a + step] = cv2.remap(
                self.heights,
                fx[:, a : a + step],
                fy[:, a : a + step],
                interpolation=cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REPLICATE,
            )
        return out.reshape(x.shape)


def cells_on_terrain(
    config: BevConfig,
    pose: np.ndarray,
    camera: np.ndarray,
    terrain: TerrainHeights,
    ground_z: float,
    s_range: tuple[float, float] = (0.3, 2.5),
    step: float = 0.05,
    refine: int = 5,
    chunk: int = 6,
) -> tuple[np.ndarray, np.ndarray]:
    """Map-frame (x, y) where each BEV cell's camera ray meets the terrain, each (rows, cols);
    NaN where the ray meets it nowhere in ``s_range``.

    ``pose``: 4x4 pose of base_link in the map (the full 6-DoF pose: roll and pitch
    matter); ``camera``: the camera's origin in base_link; ``ground_z``: the flat ground's
    z in base_link that the BEV projection assumes. The ray of a cell runs from the camera
    o through the cell's flat point p: o + s (p - o), s = 1 at p. It is sampled every
    ``step`` of s from ``s_range[0]`` to the first sample below the terrain (the first
    crossing: a crest hides what lies behind it); the crossing is then found by
    ``refine`` bisections of that step (a face of the terrain is as sharp as its grid)
    and a linear interpolation within the last interval. A ray already below the terrain
    at ``s_range[0]`` (terrain towering over the flat plane) takes that point. Samples are
    taken ``chunk`` steps at a time for the rays still above the terrain."""
    bx, by = config.cell_centres()
    pose = np.asarray(pose, float).reshape(4, 4)
    o = pose[:3, :3] @ np.asarray(camera, float).reshape(3) + pose[:3, 3]
    flat = np.stack([bx.ravel(), by.ravel(), np.full(bx.size, float(ground_z))], axis=1)
    d = flat @ pose[:3, :3].T + pose[:3, 3] - o  # (n, 3) map frame

    o32, d32 = o.astype(np.float32), d.astype(np.float32)

    def above(s: np.ndarray, rays: np.ndarray | slice = slice(None)) -> np.ndarray:
        """The rays' height over the terrain at s ((m,) or (c, m)), float32."""
        dd = d32[rays]
        return o32[2] + s * dd[:, 2] - terrain.at(o32[0] + s * dd[:, 0], o32[1] + s * dd[:, 1])

    s = np.arange(s_range[0], s_range[1] + 1e-9, step).astype(np.float32)[:, None]  # (k, 1)
    # March in chunks, each only for the rays that have not met the terrain yet (most meet it
    # near their flat point, s ~ 1, a third of the way along).
    n = d.shape[0]
    k = np.zeros(n, np.int64)
    hit = np.zeros(n, bool)
    todo = np.arange(n)
    for first in range(0, len(s), chunk):
        below = above(s[first : first + chunk], todo) < 0  # (c, m)
        got = below.any(axis=0)
        k[todo[got]] = first + below[:, got].argmax(axis=0)
        hit[todo[got]] = True
        todo = todo[~got]
        if not len(todo):
            break
    lo = s[np.maximum(k - 1, 0), 0]
    hi = s[k, 0]
    f_lo, f_hi = above(lo), above(hi)
    for _ in range(refine):  # f_lo >= 0 > f_hi where k > 0
        mid = 0.5 * (lo + hi)
        f_mid = above(mid)
        up = f_mid >= 0
        lo, f_lo = np.where(up, mid, lo), np.where(up, f_mid, f_lo)
        hi, f_hi = np.where(up, hi, mid), np.where(up, f_hi, f_mid)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(k > 0, f_lo / (f_lo - f_hi), 0.0)
    sh = np.where(k > 0, lo + np.clip(frac, 0.0, 1.0) * (hi - lo), s[0, 0])
    mx = np.where(hit, o[0] + sh * d[:, 0], np.nan).reshape(config.rows, config.cols)
    my = np.where(hit, o[1] + sh * d[:, 1], np.nan).reshape(config.rows, config.cols)
    return mx, my


def bev_cells_in_map(config: BevConfig, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Map-frame (x, y) of every BEV cell centre for the vehicle at (x, y, yaw)."""
    bx, by = config.cell_centres()
    c, s = np.cos(yaw), np.sin(yaw)
    return x + c * bx - s * by, y + s * bx + c * by


def full_mask(
    gt: GroundTruthMap,
    config: BevConfig,
    pose: tuple[float, float, float],
    valid: np.ndarray | None = None,
    cells: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Class per BEV cell (rows, cols) uint8 for the vehicle at pose (x, y, yaw); obstacles,
    cells off the grid and cells outside ``valid`` (the camera's view) are IGNORE.
    ``cells``: the map points the cells show (``cells_on_terrain``; NaN: IGNORE) instead of
    the cells' flat points under the planar pose."""
    mx, my = bev_cells_in_map(config, *pose) if cells is None else cells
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
