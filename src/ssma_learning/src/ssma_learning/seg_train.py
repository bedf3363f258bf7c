"""Training and evaluation of the BEV segmenter; its checkpoint. ROS-free.

The loss is the paper's eq. 23, class-weighted cross-entropy over labeled pixels only:
IGNORE (unlabeled, invalid, obstacle) pixels add nothing, which is what lets weak and
partial masks train the network. Class weights are inverse label frequencies of the
training masks, normalised to a mean of 1 over the classes present. Metrics count
labeled pixels: per-class recall and IoU, and their means over the classes present.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import sys

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn
from tqdm import tqdm

from ssma_learning.bev import BevConfig
from ssma_learning.bev_labels import IGNORE
from ssma_learning.checkpoint import CheckpointError, error_summary, read_payload, write_payload
from ssma_learning.segmentation import (
    CLASS_NAMES,
    MIRROR_AVERAGE,
    MobileNetSegmenter,
    SegmentationConfig,
    images_to_tensor,
)

FORMAT = "ssma_learning.segmentation/1"
#: Fig. 19: red low, yellow medium, green high (RGB); invalid cells grey.
CLASS_COLOURS = np.array([[220, 30, 30], [240, 220, 20], [30, 190, 40]], np.uint8)
INVALID_GREY = np.array([128, 128, 128], np.uint8)


@dataclasses.dataclass(frozen=True)
class SegTrainConfig:
    epochs: int = 20
    batch_size: int = 8
    lr: float = 1e-3
    weight_decay: float = 1e-5
    seed: int = 0
    flip: bool = True  #: horizontal flip of image and mask (left/right has no meaning for terrain)
    brightness: float = 0.1  #: +- fraction of multiplicative brightness jitter (lighting of the sim varies)
    progress: bool = True
    #: learning rate over the epochs: "constant" or "cosine" (to 0 by the last batch; measured no
    #: better: 91.35 against 91.55 % mean recall on full masks, 8 epochs, the same data)
    schedule: str = "constant"
    #: per-epoch validation losses (the loss curve) on at most this many evenly spaced
    #: images of each set; the final metrics always use every image. 0: all
    val_curve_images: int = 256
    #: > 0: the model returned (and saved) is an exponential moving average of the trained
    #: weights and BatchNorm statistics, updated after every Adam step, with the warm-up of
    #: :func:`warm_ema`; the per-epoch validation losses are the average's
    ema_decay: float = 0.999

    def __post_init__(self):
        if self.schedule not in ("cosine", "constant"):
            raise ValueError(f"schedule must be 'cosine' or 'constant', got {self.schedule!r}")
        if not 0.0 <= self.brightness < 1.0:
            raise ValueError(f"brightness must be in [0, 1), not {self.brightness}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in [0, 1), not {self.ema_decay}")


class SegCheckpointError(CheckpointError):
    """A segmentation checkpoint that is missing, unreadable or not one of ours; names the path."""


def class_weights(masks: np.ndarray, num_classes: int = 3) -> torch.Tensor:
    """Inverse-frequency weights of the labeled pixels, mean 1 over the classes present (0 if absent)."""
    return weights_from_counts(np.array([(masks == k).sum() for k in range(num_classes)], float))


def weights_from_counts(counts: np.ndarray) -> torch.Tensor:
    """:func:`class_weights` from per-class pixel counts."""
    counts = np.asarray(counts, float)
    present = counts > 0
    w = np.zeros(len(counts))
    w[present] = counts[present].sum() / counts[present]
    if present.any():
        w[present] /= w[present].mean()
    return torch.tensor(w, dtype=torch.float32)


def segmentation_loss(logits: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Eq. 23 normalised by the summed weights of the labeled pixels (PyTorch's weighted mean)."""
    if not (target != IGNORE).any():
        return logits.sum() * 0.0  # keeps the graph; a batch with no labels teaches nothing
    return F.cross_entropy(logits, target.long(), weight=weights, ignore_index=IGNORE)


def confusion(pred: np.ndarray, target: np.ndarray, num_classes: int = 3) -> np.ndarray:
    """(C, C) pixel counts, rows the truth, columns the prediction, over labeled pixels."""
    m = target != IGNORE
    return np.bincount(target[m].astype(np.int64) * num_classes + pred[m], minlength=num_classes**2).reshape(
        num_classes, num_classes
    )


def metrics_of(cm: np.ndarray, names=CLASS_NAMES) -> dict:
    """Recall and IoU per class in percent (None where the class never occurs) and their means."""
    tp = np.diag(cm).astype(float)
    rows, cols = cm.sum(1).astype(float), cm.sum(0).astype(float)
    present = rows > 0
    recall = np.where(present, tp / np.maximum(rows, 1), np.nan) * 100
    iou = np.where(present, tp / np.maximum(rows + cols - tp, 1), np.nan) * 100

    def pct(v):
        return None if np.isnan(v) else round(float(v), 2)

    per = {n: {"recall": pct(recall[k]), "iou": pct(iou[k]), "pixels": int(rows[k])} for k, n in enumerate(names)}
    return {
        "classes": per,
        "mean_recall": round(float(np.nanmean(recall)), 2) if present.any() else None,
        "mean_iou": round(float(np.nanmean(iou)), 2) if present.any() else None,
        "accuracy": round(float(tp.sum() / max(cm.sum(), 1) * 100), 2),
        "pixels": int(cm.sum()),
    }


def predict(
    model: MobileNetSegmenter, images: np.ndarray, batch_size: int = 16, mirror: bool = MIRROR_AVERAGE
) -> np.ndarray:
    """Class ids (N, H, W) uint8 of uint8 RGB images (N, H, W, 3) (``MobileNetSegmenter.probabilities``)."""
    model.eval()
    out = []
    with torch.no_grad():
        for i in range(0, len(images), batch_size):
            p = model.probabilities(images_to_tensor(images[i : i + batch_size]), mirror)
            out.append(p.argmax(1).to(torch.uint8).numpy())
    return np.concatenate(out) if out else np.zeros((0,) + images.shape[1:3], np.uint8)


def evaluate(
    model: MobileNetSegmenter, images: np.ndarray, masks: np.ndarray, weights: torch.Tensor, batch_size: int = 16
) -> tuple[float, np.ndarray]:
    """(mean loss, confusion matrix) of a labeled set."""
    return evaluate_masks(model, images, {"masks": masks}, weights, batch_size)["masks"]


def evaluate_masks(
    model: MobileNetSegmenter,
    images: np.ndarray,
    masks: dict[str, np.ndarray],
    weights: torch.Tensor,
    batch_size: int = 16,
    mirror: bool = MIRROR_AVERAGE,
) -> dict[str, tuple[float, np.ndarray]]:
    """name -> (mean loss over batches, confusion matrix) of several mask sets of the same
    images, with one forward pass per batch (two with ``mirror``: the confusion is of
    ``MobileNetSegmenter.probabilities``, the loss of the image's own logits)."""
    model.eval()
    losses = {k: [] for k in masks}
    cms = {k: np.zeros((3, 3), np.int64) for k in masks}
    with torch.no_grad():
        for i in range(0, len(images), batch_size):
            x = images_to_tensor(images[i : i + batch_size])
            logits = model(x)
            pred = model.probabilities(x, mirror, logits=logits).argmax(1).numpy()
            for k, m in masks.items():
                losses[k].append(float(segmentation_loss(logits, torch.from_numpy(m[i : i + batch_size]), weights)))
                cms[k] += confusion(pred, m[i : i + batch_size])
    return {k: ((float(np.mean(losses[k])) if losses[k] else float("nan")), cms[k]) for k in masks}


def _val_groups(val: dict[str, tuple[np.ndarray, np.ndarray]], limit: int) -> list[tuple[np.ndarray, dict]]:
    """Validation sets grouped by their image array (full and weak masks share images),
    each cut to at most ``limit`` evenly spaced images (0: all)."""
    groups: dict[int, tuple[np.ndarray, dict]] = {}
    for name, (images, masks) in val.items():
        groups.setdefault(id(images), (images, {}))[1][name] = masks
    out = []
    for images, masks in groups.values():
        pick = slice(None)
        if limit and len(images) > limit:
            pick = np.linspace(0, len(images) - 1, limit).astype(int)
        out.append((images[pick], {k: m[pick] for k, m in masks.items()}))
    return out


def warm_ema(decay: float):
    """AveragedModel's multi_avg_fn: an EMA whose decay at the n-th update is min(decay, n / (n + 3))."""

    def update(ema_params, model_params, n) -> None:
        k = float(n)
        get_ema_multi_avg_fn(min(decay, k / (k + 3.0)))(ema_params, model_params, n)

    return update


def _augment(x: torch.Tensor, y: torch.Tensor, cfg: SegTrainConfig, gen: torch.Generator):
    if cfg.flip:
        flip = torch.rand(len(x), generator=gen) < 0.5
        x[flip], y[flip] = x[flip].flip(-1), y[flip].flip(-1)
    if cfg.brightness > 0:
        scale = 1 + (torch.rand(len(x), 1, 1, 1, generator=gen) * 2 - 1) * cfg.brightness
        x = (x * scale).clamp_(0, 1)
    return x, y


def train_segmenter(
    model: MobileNetSegmenter,
    images: np.ndarray,
    masks: np.ndarray,
    cfg: SegTrainConfig,
    val: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> dict:
    """Trains ``model`` in place on (N, H, W, 3) uint8 images with (N, H, W) masks. ``val``: name ->
    (images, masks) evaluated after every epoch (on ``cfg.val_curve_images`` of them).
    Returns the history (losses per epoch)."""
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    weights = class_weights(masks)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps = cfg.epochs * -(-len(images) // cfg.batch_size)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(1, steps)) if cfg.schedule == "cosine" else None
    history = {"train_loss": [], "val_loss": {k: [] for k in (val or {})}, "class_weights": weights.tolist()}
    curve_sets = _val_groups(val or {}, cfg.val_curve_images)
    ema = AveragedModel(model, multi_avg_fn=warm_ema(cfg.ema_decay), use_buffers=True) if cfg.ema_decay else None
    scored = model if ema is None else ema.module
    bar = tqdm(range(cfg.epochs), desc="train-cnn", unit="epoch", file=sys.stderr, disable=not cfg.progress)
    for _ in bar:
        model.train()
        order = torch.randperm(len(images), generator=gen).numpy()
        total, n = 0.0, 0
        for i in range(0, len(order), cfg.batch_size):
            idx = np.sort(order[i : i + cfg.batch_size])
            x, y = _augment(images_to_tensor(images[idx]), torch.from_numpy(masks[idx]).long(), cfg, gen)
            loss = segmentation_loss(model(x), y, weights)
            opt.zero_grad()
            loss.backward()
            opt.step()
            if sched is not None:
                sched.step()
            if ema is not None:
                ema.update_parameters(model)
            total, n = total + loss.item() * len(idx), n + len(idx)
        history["train_loss"].append(total / max(n, 1))
        postfix = {"train": f"{history['train_loss'][-1]:.3f}"}
        for vi, masks_by_name in curve_sets:
            for name, (loss, _) in evaluate_masks(scored, vi, masks_by_name, weights, mirror=False).items():
                history["val_loss"][name].append(loss)
                postfix[name] = f"{loss:.3f}"
        bar.set_postfix(postfix)
    if ema is not None:
        model.load_state_dict(ema.module.state_dict())
    model.eval()
    return history


def overlay(image: np.ndarray, pred: np.ndarray, valid: np.ndarray, alpha: float = 0.45) -> np.ndarray:
    """Fig. 19: the BEV image beside it with the predicted classes blended over it (RGB uint8)."""
    colours = CLASS_COLOURS[np.minimum(pred, 2)]
    blend = (image * (1 - alpha) + colours * alpha).astype(np.uint8)
    blend[~valid] = INVALID_GREY
    shown = image.copy()
    shown[~valid] = INVALID_GREY
    gap = np.full((image.shape[0], 4, 3), 255, np.uint8)
    return np.concatenate([shown, gap, blend], axis=1)


def confusion_markdown(cm: np.ndarray, title: str, names=CLASS_NAMES) -> str:
    """Rows the truth, columns the prediction, in percent of each row (as the paper's Table 1)."""
    rows = cm / np.maximum(cm.sum(1, keepdims=True), 1) * 100
    lines = [
        f"### {title}",
        "",
        "| truth \\ predicted | " + " | ".join(names) + " | pixels |",
        "| --- |" + " --- |" * (len(names) + 1),
    ]
    for k, n in enumerate(names):
        lines.append(f"| {n} | " + " | ".join(f"{v:.2f}" for v in rows[k]) + f" | {int(cm[k].sum())} |")
    return "\n".join(lines) + "\n"


def write_outputs(
    out: pathlib.Path, history: dict, cms: dict[str, np.ndarray], overlays: list[np.ndarray], meta: dict
) -> dict:
    """metrics.json, loss.png, confusion.md, overlay_XX.png under ``out``; returns the metrics."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    metrics = {**meta, **{name: metrics_of(cm) for name, cm in cms.items()}, "history": history}
    _atomic_text(out / "metrics.json", json.dumps(metrics, indent=2))
    _atomic_text(
        out / "confusion.md",
        "\n".join(confusion_markdown(cm, f"validation, {name} masks (% of row)") for name, cm in cms.items()),
    )
    fig, ax = plt.subplots(figsize=(6, 4))
    epochs = np.arange(1, len(history["train_loss"]) + 1)
    ax.plot(epochs, history["train_loss"], label="train")
    for name, v in history["val_loss"].items():
        ax.plot(epochs, v, label=f"val ({name} masks)")
    ax.set_xlabel("epoch")
    ax.set_ylabel("weighted cross-entropy")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "loss.png", dpi=100)
    plt.close(fig)
    for i, img in enumerate(overlays):
        cv2.imwrite(str(out / f"overlay_{i:02d}.png"), img[..., ::-1])
    return metrics


def _atomic_text(path: pathlib.Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def save_segmenter(
    path: str | os.PathLike,
    model: MobileNetSegmenter,
    bev: BevConfig,
    class_names=CLASS_NAMES,
    meta: dict | None = None,
) -> pathlib.Path:
    """Weights + SegmentationConfig + BevConfig + class names, written atomically."""
    payload = {
        "format": FORMAT,
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "seg_config": dataclasses.asdict(model.config),
        "bev_config": dataclasses.asdict(bev),
        "class_names": list(class_names),
        "meta": meta or {},
    }
    return write_payload(path, payload)


@dataclasses.dataclass
class LoadedSegmenter:
    model: MobileNetSegmenter  #: in eval mode
    bev: BevConfig  #: the grid the model was trained on
    class_names: tuple[str, ...]
    meta: dict


def load_segmenter(path: str | os.PathLike) -> LoadedSegmenter:
    """The segmenter in ``path``; SegCheckpointError naming the path for a missing, corrupt or foreign file."""
    path = pathlib.Path(path)
    payload = read_payload(path, FORMAT, SegCheckpointError, "segmentation checkpoint")
    try:
        # The weights are in the checkpoint: the ImageNet file it started from is not needed again.
        cfg = dataclasses.replace(SegmentationConfig(**payload["seg_config"]), imagenet_weights=None)
        model = MobileNetSegmenter(cfg)
        model.load_state_dict(payload["state_dict"])
        bev = BevConfig(**payload["bev_config"])
        names = tuple(payload["class_names"])
    except (KeyError, ValueError, TypeError, AttributeError, RuntimeError) as err:
        raise SegCheckpointError(f"{path}: inconsistent checkpoint: {error_summary(err)}") from err
    model.eval()
    return LoadedSegmenter(model, bev, names, payload.get("meta", {}))
