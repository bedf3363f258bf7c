"""Online self-supervised training of the BEV segmenter's head over a frozen feature extractor. ROS-free.

The paper's Fig. 16: the CNN's "retraining layers" learn online from the LSTM's labels
projected into earlier BEV frames (``label_projection``), over a frozen feature
extractor. Here:

- The extractor is the MobileNetV2 ``features`` of a segmenter trained by ``ssma
  train-cnn`` on other worlds (no ImageNet weights are available); it is copied in and
  frozen, BatchNorm included (eval mode: its statistics do not drift either). What is
  re-initialised and learns only from the projected labels is ``retrain``: by default the
  ``classifier`` (the last, 1x1 layer) alone, the rest of the supervised CNN's head
  (``reduce_high``, ``reduce_low``, ``fuse``) frozen with the feature blocks; ``fuse`` the
  fusion layer and the classifier; ``head`` all four. Measured with ``ssma train-ssl`` on
  three scenario drives (two of the default worlds, one of other seeds; extractors trained
  with a moving average of their weights), weak / full mean recall: the classifier
  95.93 / 95.10, 95.02 / 93.37, 95.05 / 93.55; the whole head over the same extractors
  94.05 / 92.63, 94.98 / 92.87, 93.64 / 91.87. A fresh head over 16x-subsampled features
  fits the one world it drives in; a classifier over the supervised CNN's fused stride-4
  features keeps what four other worlds taught them and learns only which of them means
  which class here.
- Because the extractor is frozen, each BEV frame goes through it once: the replay
  buffer holds its features (stride 4 and stride 16, float16), not the image, and every
  SGD step runs the head only — about 20x less CPU than full forward passes. With
  ``flip`` the features of the mirrored image are cached too (left and right mean
  nothing for terrain), since flipping features is not the same as flipping the image.
- The replay buffer is bounded (``buffer_size`` frames, first in first out), and each
  new labeled frame buys ``steps_per_frame`` Adam steps on random batches from it.
- Loss: eq. 23, class-weighted cross-entropy over labeled pixels only
  (``seg_train.segmentation_loss``), with the weights of ``seg_train.class_weights``
  computed from the label counts of the frames in the buffer.
- With ``ema_decay`` > 0 the head that predicts and is saved is an exponential moving
  average of the trained head's weights, updated after every Adam step
  (``torch.optim.swa_utils.AveragedModel``). The online head's recall on worlds it never
  saw swings by 1-2 points from one evaluation to the next as the newest frames pull it
  about; the average keeps what the last ~2000 steps (~250 frames) agree on. The decay at
  the n-th update is min(ema_decay, n / (n + 3)), so the average spans at most about the
  last third of the steps so far: early in a drive it follows the head closely and the
  first, untrained heads fade out of it. The head's BatchNorm statistics are averaged
  the same way (``use_buffers``); measured on run 9's drive, copying the trained head's
  statistics instead cost 0.4 points of mean recall.
- The result is an ordinary ``MobileNetSegmenter`` (all feature blocks frozen): saved
  atomically by ``seg_train.save_segmenter``, loaded by ``load_segmenter`` and
  visual_node like a supervised one.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import os
import pathlib

import numpy as np
import torch
from torch.optim.swa_utils import AveragedModel

from ssma_learning.bev import BevConfig
from ssma_learning.bev_labels import IGNORE
from ssma_learning.seg_train import save_segmenter, segmentation_loss, warm_ema, weights_from_counts
from ssma_learning.segmentation import (
    CLASS_NAMES,
    FEATURE_BLOCKS,
    MIRROR_AVERAGE,
    SKIP_BLOCKS,
    MobileNetSegmenter,
    images_to_tensor,
)

#: SslConfig.retrain -> the head modules kept from the extractor (frozen)
RETRAIN = {"head": (), "fuse": ("reduce_high", "reduce_low"), "classifier": ("reduce_high", "reduce_low", "fuse")}


@dataclasses.dataclass(frozen=True)
class SslConfig:
    """The online trainer's knobs (defaults here only)."""

    buffer_size: int = 500  #: labeled frames kept for replay (oldest dropped first)
    batch_size: int = 8
    steps_per_frame: int = 8  #: Adam steps for each new labeled frame (16 and more overfit the drive's world)
    lr: float = 1e-3
    weight_decay: float = 1e-5
    flip: bool = True  #: also cache (and train on) the mirrored frame
    half_features: bool = True  #: cache features as float16 (half the memory; logits differ by ~1e-3)
    ema_decay: float = 0.9995  #: per Adam step; > 0: predictions and checkpoints use the averaged head
    seed: int = 0
    #: what is re-initialised and trained: "head" (reduce_high, reduce_low, fuse, classifier),
    #: "fuse" (fuse, classifier) or "classifier"; the rest of the head is the extractor's, frozen
    retrain: str = "classifier"

    def __post_init__(self):
        if self.retrain not in RETRAIN:
            raise ValueError(f"retrain must be one of {sorted(RETRAIN)}, not {self.retrain!r}")
        if self.buffer_size < 1 or self.batch_size < 1 or self.steps_per_frame < 0 or self.lr <= 0:
            raise ValueError("buffer_size and batch_size must be >= 1, steps_per_frame >= 0, lr > 0")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in [0, 1), not {self.ema_decay}")


@dataclasses.dataclass
class Features:
    """Frozen-extractor outputs of N images: stride 4 (skip) and stride 16."""

    low: torch.Tensor  #: (N, C_low, H/4, W/4)
    high: torch.Tensor  #: (N, C_high, H/16, W/16)
    size: tuple[int, int]  #: (H, W) of the images

    def __len__(self) -> int:
        return len(self.low)

    def select(self, idx) -> Features:
        return Features(self.low[idx], self.high[idx], self.size)


def head_logits(model: MobileNetSegmenter, feats: Features) -> torch.Tensor:
    """``model``'s head (``MobileNetSegmenter.head``) on cached features."""
    return model.head(feats.low.float(), feats.high.float(), feats.size)


@dataclasses.dataclass
class _Item:
    feats: Features  #: one frame (N = 1), or the frame and its mirror (N = 2)
    mask: torch.Tensor  #: (H, W) uint8
    counts: np.ndarray  #: labeled pixels per class


class SelfSupervisedTrainer:
    """A fresh classifier (``retrain``: or more of the head) over the rest of ``extractor``,
    frozen, trained online on partial masks."""

    def __init__(self, extractor: MobileNetSegmenter, config: SslConfig | None = None):
        self.config = config or SslConfig()
        cfg = self.config
        torch.manual_seed(cfg.seed)
        seg_cfg = dataclasses.replace(extractor.config, freeze_blocks=FEATURE_BLOCKS, imagenet_weights=None)
        self.model = MobileNetSegmenter(seg_cfg)  # the head keeps its fresh initialisation
        self.model.features.load_state_dict(extractor.features.state_dict())
        self.model.freeze(FEATURE_BLOCKS)
        self._kept = [getattr(self.model, name) for name in RETRAIN[cfg.retrain]]
        for name, module in zip(RETRAIN[cfg.retrain], self._kept, strict=True):
            module.load_state_dict(getattr(extractor, name).state_dict())
            module.requires_grad_(False)
        if self._kept:
            # A fresh classifier over the extractor's trained features starts at zero: every class
            # equally likely everywhere. A random one is a random mapping of the extractor's
            # clusters to the classes, and for one seed in six it is the right one (seed 0 scored
            # 92 % before any label on run 14's extractor, 3-38 % for seeds 1-4).
            torch.nn.init.zeros_(self.model.classifier.weight)
            torch.nn.init.zeros_(self.model.classifier.bias)
        self.num_classes = seg_cfg.num_classes
        self.head_params = [p for p in self.model.parameters() if p.requires_grad]
        self.opt = torch.optim.Adam(self.head_params, lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.buffer: collections.deque[_Item] = collections.deque()
        self.counts = np.zeros(self.num_classes, np.int64)  #: labeled pixels per class in the buffer
        self.frames_seen = 0
        self.steps = 0
        self._owed = 0
        self._gen = torch.Generator().manual_seed(cfg.seed)
        self._dtype = torch.float16 if cfg.half_features else torch.float32
        self.average: AveragedModel | None = None
        self._averaged_model: MobileNetSegmenter | None = None
        self.reset_average()

    def _head(self, model: MobileNetSegmenter) -> torch.nn.ModuleDict:
        """``model``'s head modules (every child but the frozen ``features``), not copied."""
        return torch.nn.ModuleDict({n: m for n, m in model.named_children() if n != "features"})

    def reset_average(self) -> None:
        """Restarts the moving average from the current head (after a load replaced it). Only
        the head is averaged (the frozen blocks never change: averaging them was 90 % of the
        update's work); the output segmenter shares the trained model's feature blocks."""
        if self.config.ema_decay > 0:
            self.average = AveragedModel(
                self._head(self.model), multi_avg_fn=warm_ema(self.config.ema_decay), use_buffers=True
            )
            out = copy.deepcopy(self.model)
            out.features = self.model.features  # frozen: shared, not copied
            for name, module in self.average.module.items():
                setattr(out, name, module)  # the averaged head, updated in place
            self._averaged_model = out.eval()

    @property
    def output_model(self) -> MobileNetSegmenter:
        """The segmenter that predicts and is saved: the averaged head with ``ema_decay``, else the trained one."""
        return self._averaged_model if self.average is not None else self.model

    @torch.no_grad()
    def encode(self, images: np.ndarray, batch_size: int = 32) -> Features:
        """Frozen features of uint8 RGB images (N, H, W, 3)."""
        feats = self.model.features.eval()
        lows, highs = [], []
        for i in range(0, len(images), batch_size):
            x = images_to_tensor(images[i : i + batch_size])
            low = feats[:SKIP_BLOCKS]((x - self.model.mean) / self.model.std)
            highs.append(feats[SKIP_BLOCKS:](low).to(self._dtype))
            lows.append(low.to(self._dtype))
        return Features(torch.cat(lows), torch.cat(highs), tuple(images.shape[1:3]))

    def add(self, image: np.ndarray, mask: np.ndarray) -> bool:
        """Adds one BEV frame (H, W, 3) uint8 with its partial mask (H, W); False when nothing is labeled."""
        counts = np.bincount(mask[mask != IGNORE].ravel(), minlength=self.num_classes)[: self.num_classes]
        if counts.sum() == 0:
            return False
        images = np.stack([image, image[:, ::-1]]) if self.config.flip else image[None]
        self.buffer.append(_Item(self.encode(images), torch.from_numpy(np.ascontiguousarray(mask)), counts))
        self.counts += counts
        while len(self.buffer) > self.config.buffer_size:
            self.counts -= self.buffer.popleft().counts
        self.frames_seen += 1
        self._owed += self.config.steps_per_frame
        return True

    def class_weights(self) -> torch.Tensor:
        return weights_from_counts(self.counts)

    def _batch(self) -> tuple[Features, torch.Tensor]:
        n = len(self.buffer)
        idx = torch.randint(n, (min(self.config.batch_size, n),), generator=self._gen).tolist()
        # The newest frame is always in the batch: what was just learned about is trained on at once.
        idx[0] = n - 1
        lows, highs, masks = [], [], []
        for i in idx:
            item = self.buffer[i]
            mirrored = len(item.feats) == 2 and bool(torch.rand(1, generator=self._gen) < 0.5)
            lows.append(item.feats.low[int(mirrored)])
            highs.append(item.feats.high[int(mirrored)])
            masks.append(item.mask.flip(-1) if mirrored else item.mask)
        size = self.buffer[0].feats.size
        return Features(torch.stack(lows), torch.stack(highs), size), torch.stack(masks).long()

    def loss(self, feats: Features, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """Eq. 23 of the head's logits on ``feats`` against ``target`` (N, H, W); IGNORE adds nothing."""
        return segmentation_loss(head_logits(self.model, feats), target, weights)

    def step(self) -> float | None:
        """The Adam steps owed for the frames added since the last call; their mean loss (None if none)."""
        if not self.buffer or self._owed == 0:
            return None
        weights = self.class_weights()
        self.model.train()  # the frozen blocks stay in eval mode (MobileNetSegmenter.train)
        for module in self._kept:
            module.eval()  # and so do the head's kept modules
        losses = []
        for _ in range(self._owed):
            feats, target = self._batch()
            loss = self.loss(feats, target, weights)
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()
            if self.average is not None:
                self.average.update_parameters(self._head(self.model))
            losses.append(loss.item())
            self.steps += 1
        self._owed = 0
        self.model.eval()
        return float(np.mean(losses))

    @torch.no_grad()
    def predict_features(self, feats: Features, batch_size: int = 32, mirrored: Features | None = None) -> np.ndarray:
        """Class ids (N, H, W) uint8 of cached features, with the current (output) head. With
        ``mirrored`` (the features of the mirrored images) the softmax is the mean of both views,
        as ``MobileNetSegmenter.probabilities`` with ``mirror``."""
        model = self.output_model.eval()
        out = []
        for i in range(0, len(feats), batch_size):
            part = slice(i, i + batch_size)
            p = head_logits(model, feats.select(part)).softmax(1)
            if mirrored is not None:
                p = 0.5 * (p + head_logits(model, mirrored.select(part)).softmax(1).flip(-1))
            out.append(p.argmax(1).to(torch.uint8).numpy())
        return np.concatenate(out) if out else np.zeros((0, *feats.size), np.uint8)

    def predict(self, images: np.ndarray, mirror: bool = MIRROR_AVERAGE) -> np.ndarray:
        """Class ids (N, H, W) uint8 of uint8 RGB images (N, H, W, 3), with the current head."""
        mirrored = self.encode(np.ascontiguousarray(images[:, :, ::-1])) if mirror else None
        return self.predict_features(self.encode(images), mirrored=mirrored)

    def save(self, path: str | os.PathLike, bev: BevConfig, meta: dict | None = None) -> pathlib.Path:
        """The current segmenter (extractor + head) as a train-cnn checkpoint, written atomically."""
        info = {"self_supervised": True, "frames": self.frames_seen, "steps": self.steps, **(meta or {})}
        return save_segmenter(path, self.output_model, bev, CLASS_NAMES[: self.num_classes], meta=info)
