"""A trainer that knows neither the model nor the data (minGPT style).

The model maps float (B, T, F) to logits (B, C); a window set (windowsets.py) gives
batches and its ``labels``. Training is seeded and deterministic on the CPU: torch's
generator drives the weights' dropout, a numpy generator of the same seed the batch
order, crops and augmentation, and torch runs its deterministic algorithms.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm import tqdm


@dataclasses.dataclass(frozen=True)
class TrainerConfig:
    epochs: int = 50
    batch_size: int = 72
    learning_rate: float = 1e-3
    weight_decay: float = 0.0  #: decoupled (AdamW); 0 is Adam
    loss: str = "cross_entropy"  #: "cross_entropy" on logits or "mae" on softmax vs one-hot
    label_smoothing: float = 0.0  #: cross_entropy only
    class_weighting: str = "none"  #: "none", "balanced" (1 / count) or "sqrt" (1 / sqrt(count))
    schedule: str = "constant"  #: "constant" or "onecycle" (warm-up then cosine decay)
    grad_clip: float = 0.0  #: max gradient norm; 0: none
    seed: int = 0
    threads: int = 2  #: torch CPU threads while training
    eval_batch_size: int = 1024

    def __post_init__(self) -> None:
        if self.loss not in ("cross_entropy", "mae"):
            raise ValueError(f"loss must be 'cross_entropy' or 'mae', got {self.loss!r}")
        if self.class_weighting not in ("none", "balanced", "sqrt"):
            raise ValueError(f"class_weighting must be none, balanced or sqrt, got {self.class_weighting!r}")
        if self.schedule not in ("constant", "onecycle"):
            raise ValueError(f"schedule must be 'constant' or 'onecycle', got {self.schedule!r}")
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError("epochs and batch_size must be >= 1")


@dataclasses.dataclass
class History:
    train_loss: list[float] = dataclasses.field(default_factory=list)  #: mean batch loss per epoch
    test_loss: list[float] = dataclasses.field(default_factory=list)  #: per epoch, when a test set is given
    test_accuracy: list[float] = dataclasses.field(default_factory=list)  #: percent, per epoch
    seconds: float = 0.0  #: wall time of fit


def class_weights(labels: np.ndarray, n_classes: int, mode: str) -> torch.Tensor | None:
    """Loss weights per class, mean 1 over the training items; None for ``none``."""
    if mode == "none":
        return None
    counts = np.bincount(labels, minlength=n_classes).astype(np.float64)
    power = 1.0 if mode == "balanced" else 0.5
    weights = np.where(counts > 0, 1.0 / np.maximum(counts, 1.0) ** power, 0.0)
    weights *= labels.size / max(float((weights[labels]).sum()), 1e-12)
    return torch.tensor(weights, dtype=torch.float32)


def loss_fn(logits: torch.Tensor, target: torch.Tensor, cfg: TrainerConfig, weights: torch.Tensor | None):
    """Mean loss of a batch under ``cfg.loss``."""
    if cfg.loss == "cross_entropy":
        return F.cross_entropy(logits, target, weight=weights, label_smoothing=cfg.label_smoothing)
    per_item = (logits.softmax(dim=1) - F.one_hot(target, logits.shape[1]).float()).abs().mean(dim=1)
    if weights is None:
        return per_item.mean()
    w = weights[target]
    return (per_item * w).sum() / w.sum()


class Trainer:
    def __init__(self, config: TrainerConfig) -> None:
        self.config = config

    def fit(self, model: nn.Module, train_set, test_set=None, desc: str = "train") -> History:
        """Trains ``model`` in place for ``epochs``; test loss and accuracy per epoch when a
        test set is given (it is never used to choose anything)."""
        cfg = self.config
        torch.set_num_threads(cfg.threads)
        torch.use_deterministic_algorithms(True)
        torch.manual_seed(cfg.seed)
        rng = np.random.default_rng(cfg.seed)
        n_classes = self._n_classes(model, train_set)
        weights = class_weights(train_set.labels, n_classes, cfg.class_weighting)
        optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
        steps_per_epoch = -(-len(train_set) // cfg.batch_size)
        scheduler = None
        if cfg.schedule == "onecycle":
            scheduler = torch.optim.lr_scheduler.OneCycleLR(
                optimizer, max_lr=cfg.learning_rate, total_steps=cfg.epochs * steps_per_epoch, pct_start=0.2
            )
        history = History()
        started = time.perf_counter()
        bar = tqdm(range(cfg.epochs), desc=desc, unit="epoch", leave=False)
        for _ in bar:
            model.train()
            order = rng.permutation(len(train_set))
            total, count = 0.0, 0
            for first in range(0, order.size, cfg.batch_size):
                index = order[first : first + cfg.batch_size]
                x, y = train_set.batch(index, rng)
                loss = loss_fn(model(x), y, cfg, weights)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.grad_clip > 0:
                    nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
                optimizer.step()
                if scheduler is not None:
                    scheduler.step()
                total += loss.item() * index.size
                count += index.size
            history.train_loss.append(total / max(count, 1))
            postfix = {"train": f"{history.train_loss[-1]:.4f}"}
            if test_set is not None and len(test_set):
                loss, accuracy = self.evaluate(model, test_set, weights)
                history.test_loss.append(loss)
                history.test_accuracy.append(accuracy)
                postfix.update(test=f"{loss:.4f}", acc=f"{accuracy:.1f}")
            bar.set_postfix(postfix)
        history.seconds = time.perf_counter() - started
        return history

    def evaluate(self, model: nn.Module, dataset, weights: torch.Tensor | None = None) -> tuple[float, float]:
        """(mean loss, accuracy in percent) of ``model`` on ``dataset``."""
        logits, labels = self.logits(model, dataset)
        loss = float(loss_fn(logits, labels, self.config, weights))
        accuracy = 100.0 * float((logits.argmax(dim=1) == labels).float().mean())
        return loss, accuracy

    def logits(self, model: nn.Module, dataset) -> tuple[torch.Tensor, torch.Tensor]:
        """Logits (N, C) and labels (N,) over every item of ``dataset``, in order."""
        model.eval()
        outputs, labels = [], []
        with torch.no_grad():
            for first in range(0, len(dataset), self.config.eval_batch_size):
                index = np.arange(first, min(first + self.config.eval_batch_size, len(dataset)))
                x, y = dataset.batch(index, None)
                outputs.append(model(x))
                labels.append(y)
        return torch.cat(outputs), torch.cat(labels)

    @staticmethod
    def _n_classes(model: nn.Module, train_set) -> int:
        x, _ = train_set.batch(np.arange(min(2, len(train_set))), None)
        was_training = model.training
        model.eval()
        with torch.no_grad():
            n = int(model(x).shape[1])
        model.train(was_training)
        return n
