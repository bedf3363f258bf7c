"""The rviz snapshot of ``ssma map-eval --snapshots``: the learned mobility map beside the
ground truth, both in the report's palette (red low, yellow medium, green high), with titles
and a legend. ROS-free: the node (nodes/map_snapshot_node.py) publishes and captures.

The scene, in rviz's fixed frame ``map``, seen from above (rviz/TopDownOrtho):

- left: the map_node's own ``mobility/markers`` (CUBE_LIST per class, coloured by the
  map_node), as a user sees the map in rviz;
- right: the ground truth of the same area, a TRIANGLE_LIST marker of flat cells in the same
  palette (obstacles dark), in the frame ``GROUND_TRUTH_FRAME``, which a static transform
  places ``offset`` m along x from ``map``, so that the marker keeps world coordinates;
- TEXT_VIEW_FACING markers: a title over each side and, under both, the legend (each class
  name in its colour). rviz draws them itself, so the legend is there for a user watching
  the same scene live, and the PNG is what rviz shows, nothing composed onto it.

The background is the report's "unexplored" grey, so that the map's unexplored cells look as
in map_vs_gt.png.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np
import yaml

from ssma_eval.table3 import CLASS_NAMES, COLORS, DARK, GREY, ClassGrid

GROUND_TRUTH_FRAME = "ssma_ground_truth"
OBSTACLE = 100  #: class value of an obstacle in the ground truth
SNAPSHOT_NAME = "map_snapshot.png"
TITLES = ("learned map (combined)", "ground truth")
#: BGR of the rviz background: the report's "unexplored" grey
BACKGROUND = GREY
#: Classes drawn as markers: low, medium, high (table3.COLORS) and obstacle (table3.DARK).
MARKER_BGR = np.vstack([COLORS, np.array([DARK], np.uint8)])
#: rviz lights the top face of a marker cube to about this fraction of its colour
#: (measured: (40, 40, 230) draws as (36, 36, 207)); the pixel check allows for it. Its
#: triangles it draws in their very colours. (A whole drive's map, at < 1 px a 0.1 m cube,
#: comes out darker still, ~0.65: rviz shades each cube's edges.)
LIGHTING = 0.9


def rgba(bgr) -> tuple[float, float, float, float]:
    """A marker's colour (r, g, b, a in [0, 1]) from a BGR triple."""
    b, g, r = (float(v) / 255.0 for v in bgr)
    return (r, g, b, 1.0)


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where things go: the area shown of the world (map frame) and the view that fits the
    learned map, the ground truth ``offset`` m to its right, the titles and the legend."""

    x0: float
    y0: float
    x1: float
    y1: float
    offset: float  #: m along x from the learned map to the ground truth's copy
    scale: float  #: rviz TopDownOrtho scale: pixels per metre
    centre: tuple[float, float]  #: view focal point (map frame)
    text_height: float  #: m, height of a title's letters
    title_y: float  #: m, baseline of the titles
    legend_y: float  #: m, baseline of the legend

    @property
    def width(self) -> float:
        return self.x1 - self.x0

    @property
    def height(self) -> float:
        return self.y1 - self.y0

    def pixel(self, x: float, y: float, screen: tuple[int, int]) -> tuple[float, float]:
        """Screen pixel (column, row) of the point (x, y) of the map frame."""
        left, top, width, height = render_area(screen)
        u = left + width / 2.0 + (x - self.centre[0]) * self.scale
        return (u, top + height / 2.0 - (y - self.centre[1]) * self.scale)

    def panels(self, screen: tuple[int, int]) -> dict[str, list[int]]:
        """Pixel boxes [u0, v0, u1, v1] of the learned map's side and the ground truth's."""
        out = {}
        for name, dx in (("learned", 0.0), ("ground_truth", self.offset)):
            u0, v0 = self.pixel(self.x0 + dx, self.y1, screen)
            u1, v1 = self.pixel(self.x1 + dx, self.y0, screen)
            out[name] = [int(round(u0)), int(round(v0)), int(round(u1)), int(round(v1))]
        return out


#: px of rviz's window round its render area (config/rviz/map_snapshot.rviz: no panels;
#: menu and tool bars above, the status bar under), measured on a 1600 x 1000 screen
CHROME_LEFT, CHROME_TOP, CHROME_RIGHT, CHROME_BOTTOM = 16, 62, 17, 30


def render_area(screen: tuple[int, int]) -> tuple[int, int, int, int]:
    """(left, top, width, height), px, of rviz's 3D view on a screen of (width, height)."""
    w, h = screen
    return CHROME_LEFT, CHROME_TOP, w - CHROME_LEFT - CHROME_RIGHT, h - CHROME_TOP - CHROME_BOTTOM


def layout(
    bounds: tuple[float, float, float, float] | None,
    gt: ClassGrid,
    screen: tuple[int, int],
    margin: float = 2.0,
    gap_px: int = 40,
    text_px: int = 26,
) -> Layout:
    """The layout of the scene for rviz on a screen of ``screen`` = (width, height) pixels.

    ``bounds`` = (x0, y0, x1, y1), m, of the learned map's markers (None: the whole ground
    truth); the area shown is that plus ``margin`` on every side. Titles and legend get
    ``text_px`` high letters, with a band of 2.5 letters above and under the maps."""
    if bounds is None:
        r = gt.resolution
        ny, nx = gt.classes.shape
        bounds = (gt.origin_x - r / 2, gt.origin_y - r / 2, gt.origin_x + (nx - 0.5) * r, gt.origin_y + (ny - 0.5) * r)
    x0, y0, x1, y1 = bounds
    x0, y0, x1, y1 = x0 - margin, y0 - margin, x1 + margin, y1 + margin
    width, height = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
    band_px = 2.5 * text_px
    _, _, view_w, view_h = render_area(screen)
    scale = min((view_w - gap_px - 20) / (2.0 * width), (view_h - 2.0 * band_px - 20) / height)
    scale = max(scale, 1e-3)
    offset = width + gap_px / scale
    text = text_px / scale
    return Layout(
        x0=x0,
        y0=y0,
        x1=x0 + width,
        y1=y0 + height,
        offset=offset,
        scale=scale,
        centre=(x0 + (width + offset) / 2.0, y0 + height / 2.0),
        text_height=text,
        title_y=y0 + height + 1.3 * text,
        legend_y=y0 - 1.3 * text,
    )


def _crop(gt: ClassGrid, area: Layout) -> tuple[int, int, int, int]:
    """(iy0, iy1, ix0, ix1): the ground truth's cells centred in the area."""
    ny, nx = gt.classes.shape
    r, eps = gt.resolution, 1e-6
    ix0 = max(int(math.ceil((area.x0 - gt.origin_x) / r - eps)), 0)
    ix1 = min(int(math.floor((area.x1 - gt.origin_x) / r + eps)) + 1, nx)
    iy0 = max(int(math.ceil((area.y0 - gt.origin_y) / r - eps)), 0)
    iy1 = min(int(math.floor((area.y1 - gt.origin_y) / r + eps)) + 1, ny)
    return iy0, max(iy1, iy0), ix0, max(ix1, ix0)


def ground_truth_triangles(gt: ClassGrid, area: Layout) -> tuple[np.ndarray, np.ndarray]:
    """The ground truth of the area as flat triangles: (n, 2) vertices, m, and (n,) their
    colour index into MARKER_BGR (0-2 the classes, 3 obstacle), 6 vertices a run of equal
    cells along x. Flat, not a CUBE_LIST: rviz shades the edges of every cube, and at the
    1-3 px a 0.25 m cell gets in a whole drive's view, that shading turns into stripes."""
    iy0, iy1, ix0, ix1 = _crop(gt, area)
    r = gt.resolution
    block = gt.classes[iy0:iy1, ix0:ix1].astype(np.int16)
    index = np.full(block.shape, -1, np.int16)
    for value in range(len(CLASS_NAMES)):
        index[block == value] = value
    index[block == OBSTACLE] = 3
    vertices, colours = [], []
    for row, iy in zip(index, range(iy0, iy1)):
        if not len(row):
            continue
        starts = np.flatnonzero(np.diff(row, prepend=-2))  # a new run where the value changes
        ends = np.append(starts[1:], len(row))
        y = gt.origin_y + iy * r
        for a, b in zip(starts, ends):
            c = int(row[a])
            if c < 0:
                continue
            xa, xb = gt.origin_x + (ix0 + a - 0.5) * r, gt.origin_x + (ix0 + b - 0.5) * r
            ya, yb = y - r / 2, y + r / 2
            vertices += [(xa, ya), (xb, ya), (xb, yb), (xa, ya), (xb, yb), (xa, yb)]
            colours += [c] * 6
    return np.asarray(vertices, float).reshape(-1, 2), np.asarray(colours, np.int16)


def legend_entries(area: Layout) -> list[tuple[str, tuple[float, float], tuple]]:
    """(text, (x, y) in the map frame, BGR) of the titles and the legend."""
    entries = [
        (TITLES[0], (area.x0 + area.width / 2.0, area.title_y), (0, 0, 0)),
        (TITLES[1], (area.x0 + area.offset + area.width / 2.0, area.title_y), (0, 0, 0)),
    ]
    words = [*CLASS_NAMES, "obstacle (ground truth)", "grey: unexplored"]
    colours = [*(tuple(int(v) for v in c) for c in COLORS), tuple(DARK), (0, 0, 0)]
    total = area.width + area.offset
    step = total / len(words)
    for k, (word, colour) in enumerate(zip(words, colours)):
        entries.append((word, (area.x0 + (k + 0.5) * step, area.legend_y), colour))
    return entries


def marker_bounds(points_by_marker) -> tuple[float, float, float, float] | None:
    """(x0, y0, x1, y1) over lists of (x, y) points, None when there are none."""
    xs, ys = [], []
    for pts in points_by_marker:
        a = np.asarray(pts, float).reshape(-1, 2)
        if len(a):
            xs += [a[:, 0].min(), a[:, 0].max()]
            ys += [a[:, 1].min(), a[:, 1].max()]
    if not xs:
        return None
    return (min(xs), min(ys), max(xs), max(ys))


def rviz_config(
    template: pathlib.Path, out: pathlib.Path, area: Layout, markers_topic: str, scene_topic: str, screen: str
) -> None:
    """The template's rviz config with the view fitted to ``area``, the map's markers from
    ``markers_topic``, the ground truth and legend from ``scene_topic``, the window the
    ``screen`` (WxHxD)."""
    config = yaml.safe_load(template.read_text())
    manager = config["Visualization Manager"]
    for display in manager["Displays"]:
        if display.get("Class") == "rviz/MarkerArray":
            learned = display["Marker Topic"].endswith("mobility/markers")
            display["Marker Topic"] = markers_topic if learned else scene_topic
    b, g, r = BACKGROUND
    manager["Global Options"]["Background Color"] = f"{r}; {g}; {b}"
    view = manager["Views"]["Current"]
    view.update(Class="rviz/TopDownOrtho", Angle=0.0, Scale=float(area.scale))
    view.update(X=float(area.centre[0]), Y=float(area.centre[1]))
    width, height = (int(v) for v in screen.split("x")[:2])
    config.setdefault("Window Geometry", {}).update({"Width": width, "Height": height, "X": 0, "Y": 0})
    out.write_text(yaml.safe_dump(config, sort_keys=False))


# ---- what a snapshot shows ------------------------------------------------------------------


def palette_classes(image: np.ndarray, tolerance: float = 45.0) -> np.ndarray:
    """Per pixel of a BGR image: the class (0 low, 1 medium, 2 high) whose colour, as rviz
    lights it (LIGHTING), is within ``tolerance`` (Euclidean, BGR), else -1. Text and the
    dark edges rviz draws round each cube are -1."""
    px = image.reshape(-1, 3).astype(np.float32)
    best = np.full(len(px), -1, np.int8)
    best_d = np.full(len(px), tolerance, np.float32)
    for c in range(len(CLASS_NAMES)):
        for f in (1.0, LIGHTING):
            d = np.linalg.norm(px - COLORS[c].astype(np.float32) * f, axis=1)
            hit = d < best_d
            best[hit], best_d[hit] = c, d[hit]
    return best.reshape(image.shape[:2])


def panel_counts(image: np.ndarray, panels: dict[str, list[int]]) -> dict[str, dict[str, int]]:
    """Pixels of each class in each panel's box (Layout.panels)."""
    classes = palette_classes(image)
    out = {}
    for name, (u0, v0, u1, v1) in panels.items():
        part = classes[max(v0, 0) : max(v1, 0), max(u0, 0) : max(u1, 0)]
        out[name] = {c_name: int((part == c).sum()) for c, c_name in enumerate(CLASS_NAMES)}
    return out
