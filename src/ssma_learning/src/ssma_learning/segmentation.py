"""MobileNetV2 segmentation of bird's-eye views into low / medium / high mobility. ROS-free.

The paper's visual classifier (section II.E) is a MobileNetV2 with a softmax over the
mobility classes at every BEV pixel. Here torchvision's ``mobilenet_v2(...).features`` is
the feature extractor, truncated after block 13 (output stride 16): the last stride-32
blocks and the 1280-channel conv add most of the compute yet, on a 128x128 BEV, leave a
4x4 map with no spatial detail left to segment. A light head fuses the stride-16 features
with a skip from block 3 (stride 4, texture detail), then upsamples bilinearly to the
input size:

    features[0:4] -> low (stride 4) ----------------------------+
    features[4:14] -> high (stride 16) -> 1x1 -> up x4 -> concat -> 3x3 -> 1x1 -> up x4 -> logits

Input: float RGB in [0, 1], (B, 3, H, W); the ImageNet mean/std normalisation happens
inside the module so callers (trainer, node) cannot disagree on it. Invalid BEV pixels
are zeros in the image: the model sees them, the loss ignores them (IGNORE labels).

Predictions (``probabilities``; visual_node, the evaluations, the map's estimates) average
the softmax of the BEV and of its left-right mirror, mirrored back (``MIRROR_AVERAGE``):
left and right mean nothing for terrain, training already mirrors its frames, and the
mean of the two views is steadier than either (measured on the scenario's evaluation
worlds: +0.1 point of mean recall for the supervised CNN, +0.2-0.5 for the
self-supervised head) at twice the inference cost (scripts/bench_cnn.py, one thread:
warp + inference of a 128x128 BEV 7.8 ms, 4.0 ms without the mirror).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import torch
import torch.nn.functional as F
import torchvision
from torch import nn

from ssma_learning.checkpoint import error_summary

CLASS_NAMES = ("low", "medium", "high")
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
SKIP_BLOCKS = 4  #: features[:4] end at stride 4: the skip branch
FEATURE_BLOCKS = 14  #: features[:14] end at stride 16 (block 14 is the next stride-2 block)
MIRROR_AVERAGE = True  #: predictions average the BEV and its left-right mirror (see above)


@dataclasses.dataclass(frozen=True)
class SegmentationConfig:
    """The segmenter's shape and how much of it is trained (defaults here only)."""

    width_mult: float = 0.5  #: MobileNetV2 width multiplier (0.5: ~4 ms a 128x128 BEV on one core)
    freeze_blocks: int = 0  #: first feature blocks kept fixed (0..14), e.g. over ImageNet weights
    head_channels: int = 32  #: channels of the head's fused features
    imagenet_weights: str | None = None  #: local state_dict of a torchvision mobilenet_v2 (same width), or None
    dropout: float = 0.1  #: before the classifier conv
    num_classes: int = 3

    def __post_init__(self):
        if not 0 < self.width_mult <= 2.0:
            raise ValueError(f"width_mult must be in (0, 2], got {self.width_mult}")
        if not 0 <= self.freeze_blocks <= FEATURE_BLOCKS:
            raise ValueError(f"freeze_blocks must be in 0..{FEATURE_BLOCKS}, got {self.freeze_blocks}")
        if self.head_channels < 1 or self.num_classes < 2 or not 0 <= self.dropout < 1:
            raise ValueError(
                f"bad head: head_channels={self.head_channels}, num_classes={self.num_classes}, dropout={self.dropout}"
            )


class WeightsError(RuntimeError):
    """An ImageNet weights file that is missing, unreadable or not a matching mobilenet_v2; names the path."""


def _out_channels(blocks: nn.Sequential) -> int:
    return int(blocks[-1].out_channels)


def _conv_bn_relu(cin: int, cout: int, k: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, padding=k // 2, bias=False), nn.BatchNorm2d(cout), nn.ReLU6(inplace=True)
    )


class MobileNetSegmenter(nn.Module):
    """Per-pixel class logits (B, C, H, W) of float RGB images (B, 3, H, W) in [0, 1]."""

    def __init__(self, config: SegmentationConfig | None = None):
        super().__init__()
        self.config = config or SegmentationConfig()
        cfg = self.config
        backbone = torchvision.models.mobilenet_v2(weights=None, width_mult=cfg.width_mult)
        if cfg.imagenet_weights:
            load_imagenet_weights(backbone, cfg.imagenet_weights)
        # One Sequential so that block i keeps its torchvision index (freeze(n), weight names).
        self.features = nn.Sequential(*list(backbone.features)[:FEATURE_BLOCKS])
        low_ch = _out_channels(self.features[:SKIP_BLOCKS])
        high_ch = _out_channels(self.features)
        h = cfg.head_channels
        self.reduce_high = _conv_bn_relu(high_ch, h, 1)
        self.reduce_low = _conv_bn_relu(low_ch, max(8, h // 2), 1)
        self.fuse = _conv_bn_relu(h + max(8, h // 2), h, 3)
        self.dropout = nn.Dropout2d(cfg.dropout)
        self.classifier = nn.Conv2d(h, cfg.num_classes, 1)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self._frozen = 0
        self.freeze(cfg.freeze_blocks)

    def freeze(self, n: int) -> None:
        """Fixes the first ``n`` feature blocks: no gradients, BatchNorm statistics frozen."""
        if not 0 <= n <= len(self.features):
            raise ValueError(f"freeze(n): n must be in 0..{len(self.features)}, got {n}")
        self._frozen = n
        for i, block in enumerate(self.features):
            for p in block.parameters():
                p.requires_grad_(i >= n)
        self.train(self.training)

    def train(self, mode: bool = True) -> MobileNetSegmenter:
        super().train(mode)
        # A frozen block must not drift through its BN running statistics either.
        for block in self.features[: self._frozen]:
            block.eval()
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - self.mean) / self.std
        low = self.features[:SKIP_BLOCKS](x)
        return self.head(low, self.features[SKIP_BLOCKS:](low), x.shape[-2:])

    def head(self, low: torch.Tensor, high: torch.Tensor, size) -> torch.Tensor:
        """Logits at ``size`` (H, W) from the feature blocks' outputs: ``low`` after the first
        SKIP_BLOCKS (stride 4), ``high`` after all of them (stride 16). The self-supervised
        trainer runs it alone on cached features of the frozen blocks."""
        high = F.interpolate(self.reduce_high(high), size=low.shape[-2:], mode="bilinear", align_corners=False)
        y = self.fuse(torch.cat([high, self.reduce_low(low)], dim=1))
        y = self.classifier(self.dropout(y))
        return F.interpolate(y, size=tuple(size), mode="bilinear", align_corners=False)

    def probabilities(
        self, x: torch.Tensor, mirror: bool = MIRROR_AVERAGE, logits: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Softmax (B, C, H, W) of images ``x`` (B, 3, H, W); with ``mirror`` the mean of it and of
        the mirrored image's softmax, mirrored back. ``logits``: ``self(x)`` when the caller has
        it already. Call in eval mode, under no_grad."""
        if mirror and logits is None:
            # The images and their mirrors in one batch: the same figures as two passes
            # (each image's result is its own), 15 against 19 ms a 128x128 BEV on one core.
            n = x.shape[0]
            both = self(torch.cat([x, x.flip(-1)])).softmax(dim=1)
            return 0.5 * (both[:n] + both[n:].flip(-1))
        p = (self(x) if logits is None else logits).softmax(dim=1)
        if mirror:
            p = 0.5 * (p + self(x.flip(-1)).softmax(dim=1).flip(-1))
        return p

    def predict_proba(self, images: np.ndarray, mirror: bool = MIRROR_AVERAGE) -> np.ndarray:
        """Softmax probabilities (N, H, W, C) float32 of uint8 RGB images (N, H, W, 3) or one (H, W, 3)."""
        single = images.ndim == 3
        x = images_to_tensor(images[None] if single else images)
        was_training = self.training
        self.eval()
        with torch.no_grad():
            p = self.probabilities(x, mirror).permute(0, 2, 3, 1).contiguous().numpy()
        self.train(was_training)
        return p[0] if single else p


def images_to_tensor(images: np.ndarray) -> torch.Tensor:
    """(N, H, W, 3) uint8 RGB -> (N, 3, H, W) float in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().div_(255.0)


def load_imagenet_weights(backbone: nn.Module, path: str | os.PathLike) -> None:
    """Loads a torchvision mobilenet_v2 state_dict from a local file into ``backbone``
    (the classifier's weights may be absent: only ``features.*`` is required)."""
    if not os.path.isfile(path):
        raise WeightsError(f"no ImageNet weights file at {path}")
    if os.path.getsize(path) == 0:
        raise WeightsError(f"{path} is not a readable state_dict: the file is empty (0 bytes)")
    try:
        # torchvision's file may predate torch.save's zip format, so checkpoint.read_payload's
        # archive checks do not apply; weights_only keeps a foreign pickle from running code.
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # a corrupt file fails in many ways; all mean the same
        raise WeightsError(
            f"{path} is not a readable state_dict (corrupt or truncated?): {error_summary(err)}"
        ) from err
    if not isinstance(state, dict) or not any(str(k).startswith("features.") for k in state):
        raise WeightsError(f"{path} is not a mobilenet_v2 state_dict (no features.* tensors)")
    features = {k: v for k, v in state.items() if k.startswith("features.")}
    expected = {k: v for k, v in backbone.state_dict().items() if k.startswith("features.")}
    missing = sorted(set(expected) - set(features))
    wrong = sorted(k for k in expected if k in features and tuple(features[k].shape) != tuple(expected[k].shape))
    if missing or wrong:
        raise WeightsError(
            f"{path} does not match mobilenet_v2 at this width: {len(missing)} missing, "
            f"{len(wrong)} of the wrong shape (e.g. {(missing + wrong)[:2]})"
        )
    backbone.load_state_dict(features, strict=False)
