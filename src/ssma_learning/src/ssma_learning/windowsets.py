"""Window datasets the trainer draws batches from (it knows nothing else about them).

A window set has ``labels`` (one per item), ``len()`` and ``batch(index, rng)`` giving
float32 (B, T, F) windows and int64 labels as tensors; ``rng`` is the trainer's seeded
generator while training (augmentation and random crops draw from it) and None when
evaluating (deterministic windows, no augmentation). Inputs are already normalised.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch


@dataclasses.dataclass(frozen=True)
class AugmentConfig:
    """Training-time augmentation, in normalised units."""

    noise_std: float = 0.0  #: white noise added to every sample
    scale_std: float = 0.0  #: per-window, per-channel gain drawn around 1 (sensor gain, load)
    channel_drop: float = 0.0  #: probability that a channel of a window is zeroed (its mean)


def augment(x: np.ndarray, cfg: AugmentConfig | None, rng: np.random.Generator | None) -> np.ndarray:
    """``x`` (B, T, F) with ``cfg``'s augmentation drawn from ``rng``; unchanged without either."""
    if cfg is None or rng is None:
        return x
    b, _, f = x.shape
    if cfg.scale_std > 0:
        x = x * (1.0 + cfg.scale_std * rng.standard_normal((b, 1, f))).astype(np.float32)
    if cfg.noise_std > 0:
        x = x + (cfg.noise_std * rng.standard_normal(x.shape)).astype(np.float32)
    if cfg.channel_drop > 0:
        x = x * (rng.random((b, 1, f)) >= cfg.channel_drop).astype(np.float32)
    return x


def _tensors(x: np.ndarray, y: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)), torch.from_numpy(y.astype(np.int64))


class ArrayWindows:
    """Fixed windows: ``x`` (N, T, F), ``labels`` (N,)."""

    def __init__(self, x: np.ndarray, labels: np.ndarray, augmentation: AugmentConfig | None = None) -> None:
        if x.shape[0] != labels.shape[0]:
            raise ValueError(f"{x.shape[0]} windows, {labels.shape[0]} labels")
        self.x = x
        self.labels = np.asarray(labels, dtype=np.int64)
        self.augmentation = augmentation

    def __len__(self) -> int:
        return int(self.labels.size)

    def batch(self, index: np.ndarray, rng: np.random.Generator | None) -> tuple[torch.Tensor, torch.Tensor]:
        return _tensors(augment(self.x[index], self.augmentation, rng), self.labels[index])


class CroppedPartitions:
    """Training windows of ``length`` samples cropped at random offsets from partitions
    ``x`` (P, L, F): ``crops`` items per partition and epoch. Evaluated (rng None), a
    crop is the partition's centre window."""

    def __init__(
        self,
        x: np.ndarray,
        labels: np.ndarray,
        length: int,
        crops: int,
        augmentation: AugmentConfig | None = None,
    ) -> None:
        if not 0 < length <= x.shape[1]:
            raise ValueError(f"window of {length} samples does not fit partitions of {x.shape[1]}")
        self.x = x
        self.partition_labels = np.asarray(labels, dtype=np.int64)
        self.length = length
        self.crops = crops
        self.augmentation = augmentation
        self.labels = np.repeat(self.partition_labels, crops)

    def __len__(self) -> int:
        return int(self.labels.size)

    def batch(self, index: np.ndarray, rng: np.random.Generator | None) -> tuple[torch.Tensor, torch.Tensor]:
        part = np.asarray(index) // self.crops
        room = self.x.shape[1] - self.length
        offset = rng.integers(0, room + 1, size=part.size) if rng is not None else np.full(part.size, room // 2)
        x = self.x[part[:, None], offset[:, None] + np.arange(self.length)[None, :]]
        return _tensors(augment(x, self.augmentation, rng), self.labels[index])


class StridedPartitions:
    """Every window of ``length`` samples every ``stride`` samples inside each partition
    of ``x`` (P, L, F), in order (partition-major): the test windows of a protocol."""

    def __init__(self, x: np.ndarray, labels: np.ndarray, length: int, stride: int) -> None:
        if not 0 < length <= x.shape[1]:
            raise ValueError(f"window of {length} samples does not fit partitions of {x.shape[1]}")
        self.x = x
        self.length = length
        self.stride = stride
        self.per_partition = (x.shape[1] - length) // stride + 1
        self.labels = np.repeat(np.asarray(labels, dtype=np.int64), self.per_partition)

    def __len__(self) -> int:
        return int(self.labels.size)

    def batch(self, index: np.ndarray, rng: np.random.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        index = np.asarray(index)
        part, k = np.divmod(index, self.per_partition)
        start = k * self.stride
        x = self.x[part[:, None], start[:, None] + np.arange(self.length)[None, :]]
        return _tensors(x, self.labels[index])
