"""Evaluation protocols: how data is split, trained on and scored, and what is written.

Real logs (csv_logs), cut into partitions of ``partition`` s (whole ones only):

- ``kfold5`` (BorealTC's): stratified k-fold over the partitions; the test windows are
  every ``window`` s window every ``stride`` s inside each test partition. Partitions of
  one run fall on both sides of a split, so this is the optimistic protocol.
- ``by-run``: whole runs held out. The runs of each class are shuffled and dealt to the
  k folds in turn (every class has at least k runs in BorealTC, so every fold tests
  every class); the test windows are as above, inside the held-out runs' partitions.

Simulator datasets (datasets.py): ``by-run`` over groups (worlds): the groups are
shuffled and dealt to min(k, groups) folds; every window of a held-out world is tested.

Training windows are random crops of the training partitions (windowsets.py); the
normalisation is fitted on the training items of each fold only and saved in the fold's
checkpoint. Under --out: per fold ``fold_<k>/`` with loss.png, confusion.png/.md,
metrics.json and checkpoint.pt, and at the top the same figures and metrics.json over
the pooled test windows of all folds (plus each fold's accuracy).
"""

from __future__ import annotations

import dataclasses
import pathlib
import time
from collections.abc import Callable

import numpy as np
import torch

from ssma_learning.checkpoint import save_checkpoint
from ssma_learning.csv_logs import CsvDataset
from ssma_learning.features import Normalization
from ssma_learning.lstm import build_model
from ssma_learning.presets import Preset
from ssma_learning.report import confusion_matrix, write_outputs
from ssma_learning.train import Trainer
from ssma_learning.windowsets import ArrayWindows, CroppedPartitions, StridedPartitions

PROTOCOLS = ("kfold5", "by-run")


@dataclasses.dataclass(frozen=True)
class ProtocolConfig:
    """config/learning.yaml ``protocol:`` overrides."""

    partition: float = 5.0  #: s, length of a partition
    window: float = 1.7  #: s, length of a classified window
    stride: float = 0.1  #: s between test windows inside a partition
    folds: int = 5

    def __post_init__(self) -> None:
        if not 0 < self.window <= self.partition:
            raise ValueError(f"window {self.window} s must be in (0, partition {self.partition} s]")
        if self.stride <= 0 or self.folds < 2:
            raise ValueError("stride must be > 0 and folds >= 2")


@dataclasses.dataclass(frozen=True)
class Partitions:
    x: np.ndarray  #: (P, L, F) float32, not normalised
    labels: np.ndarray  #: (P,) class of each partition
    runs: np.ndarray  #: (P,) index of its run in ``run_labels``
    run_labels: np.ndarray  #: (R,) class of each run (runs too short for a partition included)


def partition_runs(dataset: CsvDataset, length: int) -> Partitions:
    """Whole partitions of ``length`` samples, from the start of each run."""
    xs, labels, runs = [], [], []
    for r, run in enumerate(dataset.runs):
        count = run.features.shape[0] // length
        if count:
            xs.append(run.features[: count * length].reshape(count, length, -1))
            labels += [run.label] * count
            runs += [r] * count
    if not xs:
        raise ValueError(f"no run is as long as a partition ({length} samples)")
    return Partitions(
        np.concatenate(xs), np.asarray(labels), np.asarray(runs), np.asarray([r.label for r in dataset.runs])
    )


def stratified_folds(labels: np.ndarray, k: int, seed: int) -> list[np.ndarray]:
    """Indices of each fold's test items: each class's items shuffled and dealt in turn
    (from a random fold per class, so that remainders spread over the folds)."""
    rng = np.random.default_rng(seed)
    folds: list[list[int]] = [[] for _ in range(k)]
    for c in np.unique(labels):
        items = rng.permutation(np.flatnonzero(labels == c))
        first = int(rng.integers(k))
        for i, item in enumerate(items):
            folds[(first + i) % k].append(int(item))
    return [np.sort(np.asarray(f, dtype=np.int64)) for f in folds]


def kfold_splits(parts: Partitions, k: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(train, test) partition indices of stratified k-fold over the partitions."""
    tests = stratified_folds(parts.labels, k, seed)
    every = np.arange(parts.labels.size)
    return [(np.setdiff1d(every, test), test) for test in tests]


def by_run_splits(parts: Partitions, k: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(train, test) partition indices with whole runs held out, stratified by class."""
    test_runs = stratified_folds(parts.run_labels, k, seed)
    return [(np.flatnonzero(~np.isin(parts.runs, t)), np.flatnonzero(np.isin(parts.runs, t))) for t in test_runs]


def group_splits(groups: np.ndarray, k: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(train, test) item indices with whole groups held out, min(k, groups) folds."""
    names = np.unique(groups)
    if names.size < 2:
        raise ValueError(f"holding out whole worlds needs at least 2 groups, the dataset has {names.size}")
    order = np.random.default_rng(seed).permutation(names)
    k = min(k, names.size)
    return [
        (np.flatnonzero(~np.isin(groups, order[f::k])), np.flatnonzero(np.isin(groups, order[f::k]))) for f in range(k)
    ]


# (train indices, test indices) -> (train set, test set, normalisation fitted on train).
SetMaker = Callable[[np.ndarray, np.ndarray], tuple[object, object, Normalization]]


def partition_sets(parts: Partitions, preset: Preset, window: int, stride: int) -> SetMaker:
    def make(train: np.ndarray, test: np.ndarray):
        norm = Normalization.fit(parts.x[train])
        train_set = CroppedPartitions(
            norm.apply(parts.x[train]), parts.labels[train], window, preset.crops_per_partition, preset.augmentation
        )
        test_set = StridedPartitions(norm.apply(parts.x[test]), parts.labels[test], window, stride)
        return train_set, test_set, norm

    return make


def window_sets(x: np.ndarray, labels: np.ndarray, preset: Preset) -> SetMaker:
    def make(train: np.ndarray, test: np.ndarray):
        norm = Normalization.fit(x[train])
        train_set = ArrayWindows(norm.apply(x[train]), labels[train], preset.augmentation)
        return train_set, ArrayWindows(norm.apply(x[test]), labels[test]), norm

    return make


def run_folds(
    splits: list[tuple[np.ndarray, np.ndarray]],
    make_sets: SetMaker,
    preset: Preset,
    feature_names: tuple[str, ...],
    class_names: tuple[str, ...],
    window: int,
    out: pathlib.Path,
    title: str,
    extra: dict,
    max_folds: int | None = None,
    log: Callable[[str], None] = print,
) -> dict:
    """Trains and tests every fold; writes the per-fold and pooled outputs under ``out``."""
    started = time.perf_counter()
    total = np.zeros((len(class_names), len(class_names)), dtype=np.int64)
    train_curves, test_curves, folds = [], [], []
    for f, (train, test) in enumerate(splits[:max_folds]):
        train_set, test_set, norm = make_sets(train, test)
        torch.manual_seed(preset.trainer.seed)
        model = build_model(preset.model_kind, preset.model, len(feature_names), len(class_names))
        trainer = Trainer(preset.trainer)
        history = trainer.fit(model, train_set, test_set, desc=f"fold {f + 1}/{len(splits)}")
        logits, truth = trainer.logits(model, test_set)
        counts = confusion_matrix(truth.numpy(), logits.argmax(dim=1).numpy(), len(class_names))
        total += counts
        fold_dir = out / f"fold_{f}"
        fold_extra = {"fold": f, "train_items": len(train_set), "train_seconds": history.seconds}
        result = write_outputs(
            fold_dir, counts, class_names, [history.train_loss], [history.test_loss], f"{title} fold {f}", fold_extra
        )
        save_checkpoint(
            fold_dir / "checkpoint.pt",
            model,
            preset.model_kind,
            preset.model,
            norm,
            feature_names,
            class_names,
            window,
            meta={"title": title, "fold": f, "preset": preset.name, **extra},
        )
        log(f"fold {f}: accuracy {result['accuracy']:.2f} % on {result['windows']} windows ({history.seconds:.0f} s)")
        train_curves.append(history.train_loss)
        test_curves.append(history.test_loss)
        folds.append({k: result[k] for k in ("accuracy", "recall", "mean_recall", "windows")} | fold_extra)
    accuracies = [f["accuracy"] for f in folds]
    summary = {
        **extra,
        "preset": preset.name,
        "epochs": preset.trainer.epochs,
        "seed": preset.trainer.seed,
        "folds": folds,
        "fold_accuracy_mean": float(np.mean(accuracies)),
        "fold_accuracy_std": float(np.std(accuracies)),
        "wall_seconds": time.perf_counter() - started,
    }
    return write_outputs(out, total, class_names, train_curves, test_curves, title, summary)
