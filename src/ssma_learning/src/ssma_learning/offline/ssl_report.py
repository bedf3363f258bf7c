"""What ``ssma train-ssl`` reports: mean recalls, the learning curve's minutes to 90 % of the
final figure (``minutes_to_share``) and its plot, the projected labels' statistics and their
agreement with the run's ground truth (``LabelStats``).
"""

from __future__ import annotations

import pathlib

import numpy as np

from ssma_learning.bev_labels import IGNORE

#: minutes_to_90pct: the first curve point reaching this share of the final mean recall
SHARE_OF_FINAL = 0.9


def recalls_of(cm) -> dict:
    """Per-class and mean recall (%) of a confusion matrix."""
    from ssma_learning.seg_train import metrics_of

    m = metrics_of(cm)
    return {**{k: v["recall"] for k, v in m["classes"].items()}, "mean": m["mean_recall"]}


def minutes_to_share(curve: list[dict], key: str, share: float = SHARE_OF_FINAL) -> float | None:
    """Minutes at which ``key`` first reaches ``share`` of its final (last) value, counting only
    points after the head has trained on a frame: a random head over discriminative frozen
    features can score well above chance, and that is not learning."""
    trained = [p for p in curve if p.get("frames", 1) > 0 and p.get(key) is not None]
    if not trained or curve[-1].get(key) is None:
        return None
    target = share * curve[-1][key]
    return next((p["minutes"] for p in trained if p[key] >= target), None)


class LabelStats:
    """Projected labels per class and their agreement with the run's ground truth (a sanity figure):
    the class where each cell's camera ray meets the terrain when the world has its heights
    (``terrain``) and the frame was labeled along the rays, else the class under its flat point."""

    def __init__(self, gt, bev, terrain=None):
        self.gt, self.bev, self.terrain = gt, bev, terrain
        self.pixels = np.zeros(3, np.int64)
        self.cm = np.zeros((3, 3), np.int64)  # rows: ground truth, columns: projected label
        self.frames = 0

    def add(self, frame) -> None:
        from ssma_learning.bev_labels import cells_on_terrain, full_mask
        from ssma_learning.seg_train import confusion

        self.frames += 1
        labeled = frame.mask != IGNORE
        self.pixels += np.bincount(frame.mask[labeled], minlength=3)[:3]
        if self.gt is not None:
            cells, rays = None, frame.rays
            if self.terrain is not None and rays is not None:
                cells = cells_on_terrain(self.bev, rays.base, rays.camera, self.terrain, rays.ground_z)
            truth = full_mask(self.gt, self.bev, frame.pose, cells=cells)
            both = labeled & (truth != IGNORE)
            self.cm += confusion(frame.mask[both], truth[both])

    def summary(self, labeler_stats: dict) -> dict:
        from ssma_learning.segmentation import CLASS_NAMES

        out = {
            **labeler_stats,
            "trained_frames": self.frames,
            "pixels": {n: int(v) for n, v in zip(CLASS_NAMES, self.pixels, strict=True)},
        }
        if self.gt is not None and self.cm.sum():
            out["agreement_with_ground_truth"] = round(float(np.trace(self.cm) / self.cm.sum() * 100), 2)
            out["agreement_per_label"] = {
                n: (round(float(self.cm[k, k] / self.cm[:, k].sum() * 100), 2) if self.cm[:, k].sum() else None)
                for k, n in enumerate(CLASS_NAMES)
            }
            out["confusion_truth_by_label"] = self.cm.tolist()
        return out


def plot_curve(path: pathlib.Path, curve: list[dict], drive_ends: list[float] = ()) -> None:
    """The learning curve; ``drive_ends``: minutes at which all drives but the last ended (grey lines)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    trained = [p for p in curve if p["frames"] > 0]
    untrained = [p for p in curve if p["frames"] == 0][:1]
    for key, label in (("weak_mean", "weak masks"), ("full_mean", "full masks")):
        values = [np.nan if p[key] is None else p[key] for p in trained]
        (line,) = ax.plot([p["minutes"] for p in trained], values, marker="o", ms=3, label=f"mean recall, {label}")
        if untrained and untrained[0][key] is not None:  # the random head before any label: not learning
            ax.plot([0.0], [untrained[0][key]], marker="x", color=line.get_color(), ls="none")
        if curve and curve[-1][key] is not None:
            ax.axhline(SHARE_OF_FINAL * curve[-1][key], color=line.get_color(), ls=":", lw=1)
    for minute in drive_ends:
        ax.axvline(minute, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("minutes of simulated driving" + (" (dashed: the next drive starts)" if drive_ends else ""))
    ax.set_ylabel("mean recall on validation worlds (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title("self-supervised head (x: untrained head; dotted: 90 % of final)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
