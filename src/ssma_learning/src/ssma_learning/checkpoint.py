"""Checkpoints: weights + model config + normalisation + feature and class names, written
atomically (a temporary file beside the target, then os.replace), and the classifier an
online node loads from one."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import pickle
import zipfile

import numpy as np
import torch
from torch import nn

from ssma_learning.features import Normalization
from ssma_learning.lstm import build_model, model_config_from_dict

FORMAT = "ssma_learning.checkpoint/1"


class CheckpointError(RuntimeError):
    """A checkpoint that is missing, unreadable or not one of ours; the message names the path."""


def save_checkpoint(
    path: str | os.PathLike,
    model: nn.Module,
    model_kind: str,
    model_config: object,
    normalization: Normalization,
    feature_names: tuple[str, ...],
    class_names: tuple[str, ...],
    window: int,
    meta: dict | None = None,
) -> pathlib.Path:
    """Writes the checkpoint to ``path`` (atomically) and returns the path. ``window``: samples per window."""
    payload = {
        "format": FORMAT,
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "model_kind": model_kind,
        "model_config": dataclasses.asdict(model_config),
        "normalization": normalization.to_dict(),
        "feature_names": list(feature_names),
        "class_names": list(class_names),
        "window": int(window),
        "meta": meta or {},
    }
    return write_payload(path, payload)


def write_payload(path: str | os.PathLike, payload: dict) -> pathlib.Path:
    """torch.save of ``payload`` to ``path`` atomically: a temporary file beside it, then os.replace."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def read_payload(path: str | os.PathLike, error: type[Exception] | None = None, what: str = "checkpoint") -> dict:
    """The tensors-only payload in ``path``; ``error`` (CheckpointError by default) naming the
    path for a missing, truncated or corrupt file."""
    error = error or CheckpointError
    path = pathlib.Path(path)
    if not path.is_file():
        raise error(f"no {what} at {path}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, OSError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError) as err:
        raise error(f"{path} is not a readable checkpoint (corrupt or truncated?): {err}") from err


@dataclasses.dataclass
class MobilityClassifier:
    """A trained model with what it needs to classify raw windows."""

    model: nn.Module  #: in eval mode
    normalization: Normalization
    feature_names: tuple[str, ...]
    class_names: tuple[str, ...]
    window: int  #: samples per window
    meta: dict

    def predict_proba(self, windows: np.ndarray) -> np.ndarray:
        """Class probabilities (B, C) of raw (not normalised) windows (B, T, F) or one (T, F)."""
        windows = np.asarray(windows, dtype=np.float32)
        single = windows.ndim == 2
        x = torch.from_numpy(self.normalization.apply(windows[None] if single else windows))
        self.model.eval()
        with torch.no_grad():
            p = self.model(x).softmax(dim=1).numpy()
        return p[0] if single else p


def load_checkpoint(path: str | os.PathLike) -> MobilityClassifier:
    """The classifier in ``path``. Raises CheckpointError for a missing, truncated or
    foreign file, naming the path and what is wrong."""
    path = pathlib.Path(path)
    payload = read_payload(path)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not an {FORMAT} checkpoint")
    try:
        config = model_config_from_dict(payload["model_kind"], payload["model_config"])
        names = tuple(payload["feature_names"])
        classes = tuple(payload["class_names"])
        model = build_model(payload["model_kind"], config, len(names), len(classes))
        model.load_state_dict(payload["state_dict"])
        normalization = Normalization.from_dict(payload["normalization"])
    except (KeyError, ValueError, TypeError, RuntimeError) as err:
        raise CheckpointError(f"{path}: inconsistent checkpoint: {err}") from err
    model.eval()
    return MobilityClassifier(model, normalization, names, classes, int(payload["window"]), payload.get("meta", {}))
