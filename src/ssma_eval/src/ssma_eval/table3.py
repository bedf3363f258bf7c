"""The paper's Table 3: per-class error of mobility maps against the ground truth. ROS-free.

The paper (sec. VII): the map "can be subtracted from a base ground-truth map ... Separating
mobility classes and not considering areas unexplored by the vehicle this process can be
treated as a per class matrix subtraction and normalization". Here, on the ground-truth
lattice, for one map and class c:

    E     = cells the map has a class for (explored) whose ground truth is low, medium or high
            (obstacle and unlabeled ground-truth cells are left out)
    M_c   = 1 where the map says c, else 0;  G_c = 1 where the ground truth says c, else 0
    e_c   = sum over E of |M_c - G_c|  /  |E|
    mean  = (e_low + e_medium + e_high) / 3

e_c is the fraction of explored cells whose membership of class c is wrong (a false positive
or a false negative of c). One normaliser for every class keeps e_c defined when a class is
absent from the explored cells, bounded by [0, 1] and comparable across classes and maps; a
misclassified cell counts in two classes, so ``mean`` = 2/3 of the map's error rate. The
confusion matrix of every map is kept beside the figures, so other normalisations (by the
class's cells, 1 - IoU) can be recomputed from the results.
"""

from __future__ import annotations

import dataclasses
import pathlib

import cv2
import numpy as np
import yaml

CLASS_NAMES = ("low", "medium", "high")
UNEXPLORED = 255  #: class value of a cell the map has no evidence for (ssma_map's export)
MAPS = ("cnn", "lstm", "combined")  #: the columns of Table 3
PAPER_TABLE3 = {  #: the paper's Table 3 (its CNN mean, 0.17, is not the mean of its rows)
    "cnn": {"low": 0.21, "medium": 0.12, "high": 0.05, "mean": 0.17},
    "lstm": {"low": 0.15, "medium": 0.08, "high": 0.03, "mean": 0.09},
    "combined": {"low": 0.12, "medium": 0.07, "high": 0.03, "mean": 0.07},
}
FORMULA = (
    "e_c = sum_{i in E} |M_c(i) - G_c(i)| / |E|, mean = (e_low + e_medium + e_high) / 3; "
    "E = cells of the ground-truth lattice the map has a class for and whose ground truth is "
    "low/medium/high; M_c, G_c = 1 where the map / ground truth says class c, else 0"
)
# BGR of the figures: red low, yellow medium, green high (as the map's markers).
COLORS = np.array([(40, 40, 230), (30, 215, 240), (50, 190, 30)], np.uint8)
GREY = (150, 150, 150)  # unexplored
DARK = (60, 60, 60)  # ground-truth obstacle or unlabeled


@dataclasses.dataclass(frozen=True)
class ClassGrid:
    """Classes on a lattice: ``classes[iy, ix]`` is centred at (origin_x + ix res, origin_y + iy res)."""

    classes: np.ndarray  #: (ny, nx) uint8
    origin_x: float
    origin_y: float
    resolution: float

    @classmethod
    def load(cls, directory: str | pathlib.Path, meta_name: str) -> ClassGrid:
        """A grid written in ssma_sim's ground_truth_io layout (image row 0 = largest y):
        ``meta_name`` is terrain.yaml (ground truth) or mobility.yaml (a saved map)."""
        meta_path = pathlib.Path(directory) / meta_name
        try:
            meta = yaml.safe_load(meta_path.read_text())
            image = cv2.imread(str(meta_path.parent / meta["class_image"]), cv2.IMREAD_UNCHANGED)
            shape = (int(meta["height"]), int(meta["width"]))
            grid = cls(
                np.ascontiguousarray(image[::-1]) if image is not None else None,
                float(meta["origin_x"]),
                float(meta["origin_y"]),
                float(meta["resolution"]),
            )
        except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as err:
            raise ValueError(f"{meta_path}: not a class grid description ({type(err).__name__}: {err})") from err
        if grid.classes is None or grid.classes.shape != shape:
            raise ValueError(f"{meta_path}: class image {meta['class_image']} missing or not {shape[1]}x{shape[0]}")
        return grid

    def on_lattice_of(self, other: ClassGrid, fill: int = UNEXPLORED) -> np.ndarray:
        """This grid's classes on ``other``'s cells (same resolution, offsets a whole number
        of cells); ``fill`` where this grid has no cell."""
        if abs(self.resolution - other.resolution) > 1e-6 * other.resolution:
            raise ValueError(
                f"grid resolution {self.resolution} m differs from the ground truth's {other.resolution} m"
            )
        dx = (self.origin_x - other.origin_x) / other.resolution
        dy = (self.origin_y - other.origin_y) / other.resolution
        if abs(dx - round(dx)) > 1e-3 or abs(dy - round(dy)) > 1e-3:
            raise ValueError(
                f"grid origin ({self.origin_x}, {self.origin_y}) is not on the ground-truth lattice "
                f"({other.origin_x}, {other.origin_y}, {other.resolution} m)"
            )
        dx, dy = int(round(dx)), int(round(dy))
        out = np.full(other.classes.shape, fill, np.uint8)
        ny, nx = self.classes.shape
        y0, x0 = max(dy, 0), max(dx, 0)
        y1, x1 = min(dy + ny, out.shape[0]), min(dx + nx, out.shape[1])
        if y1 > y0 and x1 > x0:
            out[y0:y1, x0:x1] = self.classes[y0 - dy : y1 - dy, x0 - dx : x1 - dx]
        return out


def evaluated_cells(map_classes: np.ndarray, gt_classes: np.ndarray) -> np.ndarray:
    """The set E of the formula: explored by the map, low/medium/high in the ground truth."""
    return (map_classes < len(CLASS_NAMES)) & (gt_classes < len(CLASS_NAMES))


def confusion(map_classes: np.ndarray, gt_classes: np.ndarray) -> np.ndarray:
    """(3, 3) cell counts over E: row = ground-truth class, column = map class."""
    e = evaluated_cells(map_classes, gt_classes)
    k = len(CLASS_NAMES)
    return np.bincount(gt_classes[e].astype(np.int64) * k + map_classes[e], minlength=k * k).reshape(k, k)


def class_errors(cm: np.ndarray) -> dict[str, float | None]:
    """e_c of every class and their mean from a confusion matrix (None when E is empty).

    sum over E of |M_c - G_c| = false negatives + false positives of c = row c + column c
    of the confusion matrix without the diagonal, counted twice."""
    n = int(cm.sum())
    out: dict[str, float | None] = {}
    for c, name in enumerate(CLASS_NAMES):
        wrong = int(cm[c, :].sum() + cm[:, c].sum() - 2 * cm[c, c])
        out[name] = wrong / n if n else None
    out["mean"] = float(np.mean([out[c] for c in CLASS_NAMES])) if n else None
    return out


def table3_errors(map_classes: np.ndarray, gt_classes: np.ndarray) -> dict[str, float | None]:
    """e_low, e_medium, e_high and their mean for a map against the ground truth (same lattice)."""
    return class_errors(confusion(map_classes, gt_classes))


def evaluate_maps(maps: dict[str, np.ndarray], gt: ClassGrid) -> dict:
    """Table 3 of maps already on the ground-truth lattice: errors, confusion, explored cells
    and coverage (a map's evaluated cells over those of all maps together)."""
    cell_area = gt.resolution**2
    union = np.zeros(gt.classes.shape, bool)
    for classes in maps.values():
        union |= evaluated_cells(classes, gt.classes)
    n_union = int(union.sum())
    result = {"errors": {}, "maps": {}}
    for name, classes in maps.items():
        cm = confusion(classes, gt.classes)
        n = int(cm.sum())
        explored = int((classes < len(CLASS_NAMES)).sum())
        result["errors"][name] = _rounded(class_errors(cm))
        result["maps"][name] = {
            "explored_cells": explored,
            "evaluated_cells": n,
            "excluded_cells": explored - n,  # explored, but obstacle/unlabeled/off the ground truth
            "explored_area_m2": round(explored * cell_area, 2),
            "coverage": round(n / n_union, 4) if n_union else None,
            "accuracy": round(float(np.trace(cm)) / n, 4) if n else None,
            "confusion": cm.tolist(),
        }
    result["explored_cells"] = n_union
    result["explored_area_m2"] = round(n_union * cell_area, 2)
    return result


def _rounded(errors: dict) -> dict:
    return {k: (None if v is None else round(float(v), 4)) for k, v in errors.items()}


def markdown(result: dict, title: str = "") -> str:
    """Table 3 in the paper's layout (rows Low/Medium/High/MEAN), with the paper's values."""

    def fmt(v):
        return "-" if v is None else f"{v:.3f}"

    errors = result["errors"]
    lines = [
        f"# Table 3{': ' + title if title else ''}",
        "",
        "Ground truth against the CNN-only, LSTM-only and combined (proprioception + self-supervised",
        "CNN) maps; per-class error over explored cells (lower is better). Paper values in brackets.",
        "",
        "| Mobility | CNN map | LSTM map | Combined map |",
        "| --- | --- | --- | --- |",
    ]
    for key in (*CLASS_NAMES, "mean"):
        label = "**MEAN**" if key == "mean" else key.capitalize()
        cells = [f"{fmt(errors.get(m, {}).get(key))} ({PAPER_TABLE3[m][key]:.2f})" for m in MAPS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"Formula: {FORMULA}.",
        "A misclassified cell counts in two classes, so MEAN = 2/3 of the map's cell error rate.",
        "",
        "| Map | explored cells | evaluated cells | explored m^2 | coverage | accuracy |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for m in MAPS:
        s = result["maps"].get(m)
        if s is None:
            continue
        acc = "-" if s["accuracy"] is None else f"{100 * s['accuracy']:.1f} %"
        cov = "-" if s["coverage"] is None else f"{100 * s['coverage']:.1f} %"
        lines.append(
            f"| {m} | {s['explored_cells']} | {s['evaluated_cells']} | {s['explored_area_m2']:.1f} | {cov} | {acc} |"
        )
    lines += [
        "",
        f"Explored by any map: {result['explored_cells']} cells, {result['explored_area_m2']:.1f} m^2. "
        "Coverage = a map's evaluated cells / the cells evaluated in any map.",
        "",
    ]
    return "\n".join(lines)


def _panel(classes: np.ndarray, explored: np.ndarray | None, crop, scale: int) -> np.ndarray:
    """BGR image of classes (row = iy) over ``crop`` = (y0, y1, x0, x1), north up."""
    y0, y1, x0, x1 = crop
    c = classes[y0:y1, x0:x1]
    img = np.empty(c.shape + (3,), np.uint8)
    img[:] = DARK if explored is None else GREY
    known = c < len(CLASS_NAMES)
    img[known] = COLORS[c[known]]
    if explored is not None:
        img[~explored[y0:y1, x0:x1]] = GREY
    img = img[::-1]  # row 0 = largest y
    return cv2.resize(img, (img.shape[1] * scale, img.shape[0] * scale), interpolation=cv2.INTER_NEAREST)


def comparison_figure(
    gt: ClassGrid,
    maps: dict[str, np.ndarray],
    errors: dict[str, dict],
    path_xy: np.ndarray | None = None,
    margin: float = 3.0,
    max_panel_px: int = 640,
) -> np.ndarray:
    """Ground truth next to the maps (red low, yellow medium, green high, unexplored grey,
    ground-truth obstacles dark), cropped to the explored area, the driven path in blue."""
    union = np.zeros(gt.classes.shape, bool)
    for classes in maps.values():
        union |= classes < len(CLASS_NAMES)
    ny, nx = gt.classes.shape
    if union.any():
        iy, ix = np.nonzero(union)
        m = int(round(margin / gt.resolution))
        crop = (max(iy.min() - m, 0), min(iy.max() + m + 1, ny), max(ix.min() - m, 0), min(ix.max() + m + 1, nx))
    else:
        crop = (0, ny, 0, nx)
    scale = max(1, min(8, max_panel_px // max(crop[1] - crop[0], crop[3] - crop[2])))
    panels = [("ground truth", _panel(gt.classes, None, crop, scale))]
    for name, classes in maps.items():
        mean = errors.get(name, {}).get("mean")
        label = f"{name}: mean error {mean:.3f}" if mean is not None else f"{name}: nothing explored"
        panels.append((label, _panel(classes, classes < len(CLASS_NAMES), crop, scale)))
    if path_xy is not None and len(path_xy) > 1:
        px = (path_xy[:, 0] - gt.origin_x) / gt.resolution - crop[2] + 0.5
        py = (crop[1] - crop[0]) - ((path_xy[:, 1] - gt.origin_y) / gt.resolution - crop[0] + 0.5)
        pts = np.round(np.stack([px, py], axis=1) * scale).astype(np.int32).reshape(-1, 1, 2)
        for _, img in panels:
            cv2.polylines(img, [pts], False, (200, 60, 20), max(1, scale // 2), cv2.LINE_AA)
    header = 28
    out = []
    for label, img in panels:
        canvas = np.full((img.shape[0] + header, img.shape[1] + 8, 3), 255, np.uint8)
        canvas[header:, 4:-4] = img
        cv2.putText(canvas, label, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        out.append(canvas)
    return np.concatenate(out, axis=1)
