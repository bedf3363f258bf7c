"""What a training run leaves under --out: the loss curve (the paper's Fig. 13), the
confusion matrix as PNG and Markdown (Table 1: rows the ground truth, values in percent
of the row) and metrics.json (accuracy and per-class recall, in percent)."""

from __future__ import annotations

import json
import os
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - after choosing the headless backend
import numpy as np  # noqa: E402


def confusion_matrix(truth: np.ndarray, predicted: np.ndarray, n_classes: int) -> np.ndarray:
    """Counts (n_classes, n_classes): row = ground truth, column = prediction."""
    counts = np.zeros((n_classes, n_classes), dtype=np.int64)
    np.add.at(counts, (np.asarray(truth, dtype=np.int64), np.asarray(predicted, dtype=np.int64)), 1)
    return counts


def row_percent(counts: np.ndarray) -> np.ndarray:
    """Each row in percent of its total (0 for an empty row)."""
    totals = counts.sum(axis=1, keepdims=True)
    return np.where(totals > 0, 100.0 * counts / np.maximum(totals, 1), 0.0)


def metrics(counts: np.ndarray, class_names: tuple[str, ...]) -> dict:
    """accuracy, per-class recall and their mean (percent), and the support per class."""
    total = int(counts.sum())
    recall = np.diag(row_percent(counts))
    present = counts.sum(axis=1) > 0
    return {
        "accuracy": 100.0 * float(np.trace(counts)) / total if total else 0.0,
        "recall": {name: float(r) for name, r in zip(class_names, recall, strict=True)},
        "mean_recall": float(recall[present].mean()) if present.any() else 0.0,
        "support": {name: int(n) for name, n in zip(class_names, counts.sum(axis=1), strict=True)},
        "windows": total,
    }


def confusion_markdown(counts: np.ndarray, class_names: tuple[str, ...], title: str = "") -> str:
    """A Markdown table: rows ground truth, columns prediction, percent of the row."""
    pct = row_percent(counts)
    lines = [f"**{title}**", ""] if title else []
    lines.append("| ground truth \\ predicted | " + " | ".join(class_names) + " | windows |")
    lines.append("| --- |" + " ---: |" * (len(class_names) + 1))
    for i, name in enumerate(class_names):
        cells = " | ".join(f"{v:.2f}" for v in pct[i])
        lines.append(f"| {name} | {cells} | {int(counts[i].sum())} |")
    return "\n".join(lines) + "\n"


def plot_confusion(path: pathlib.Path, counts: np.ndarray, class_names: tuple[str, ...], title: str) -> None:
    pct = row_percent(counts)
    fig, ax = plt.subplots(figsize=(1.3 * len(class_names) + 2.5, 1.1 * len(class_names) + 1.8))
    ax.imshow(pct, cmap="Blues", vmin=0.0, vmax=100.0)
    for i in range(len(class_names)):
        for j in range(len(class_names)):
            ax.text(j, i, f"{pct[i, j]:.1f}", ha="center", va="center", color="white" if pct[i, j] > 50 else "black")
    ax.set_xticks(range(len(class_names)), class_names, rotation=30, ha="right")
    ax.set_yticks(range(len(class_names)), class_names)
    ax.set_xlabel("predicted")
    ax.set_ylabel("ground truth")
    ax.set_title(title)
    fig.tight_layout()
    _save(fig, path)


def plot_losses(path: pathlib.Path, train: list[list[float]], test: list[list[float]], title: str) -> None:
    """Train and test loss per epoch; several runs (folds) are averaged, epoch by epoch."""
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for curves, label in ((train, "train"), (test, "test")):
        curves = [c for c in curves if c]
        if curves:
            length = min(len(c) for c in curves)
            mean = np.mean([c[:length] for c in curves], axis=0)
            ax.plot(np.arange(1, length + 1), mean, label=label)
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save(fig, path)


def write_outputs(
    out: pathlib.Path,
    counts: np.ndarray,
    class_names: tuple[str, ...],
    train_losses: list[list[float]],
    test_losses: list[list[float]],
    title: str,
    extra: dict,
) -> dict:
    """loss.png, confusion.png, confusion.md and metrics.json under ``out``; returns the metrics."""
    out.mkdir(parents=True, exist_ok=True)
    result = {**metrics(counts, class_names), "confusion": counts.tolist(), "class_names": list(class_names), **extra}
    plot_losses(out / "loss.png", train_losses, test_losses, f"{title}: loss")
    plot_confusion(out / "confusion.png", counts, class_names, f"{title}: {result['accuracy']:.2f} %")
    _write_text(
        out / "confusion.md", confusion_markdown(counts, class_names, f"{title}: accuracy {result['accuracy']:.2f} %")
    )
    _write_text(out / "metrics.json", json.dumps(result, indent=2) + "\n")
    return result


def _save(fig, path: pathlib.Path) -> None:
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    os.replace(tmp, path)


def _write_text(path: pathlib.Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
