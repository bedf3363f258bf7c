"""Checkpoints: weights + model config + normalisation + feature and class names, written
atomically (a temporary file beside the target, flushed and fsynced, then os.replace), and
the classifier an online node loads from one.

Reading trusts nothing in the file: before torch.load sees it, the zip archive that
torch.save writes is checked (it starts as one, its directory is at the end, every entry
lies inside the file and matches its CRC-32), so a truncated, random or corrupt file is
refused with what is wrong rather than with an unpickler's message."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import zipfile

import numpy as np
import torch
from torch import nn

from ssma_learning.features import Normalization
from ssma_learning.lstm import build_model, model_config_from_dict

FORMAT = "ssma_learning.checkpoint/1"
#: What each of the workspace's checkpoint formats holds, for the message about a wrong one.
KNOWN_FORMATS = {
    FORMAT: "a proprioceptive classifier (train-lstm)",
    "ssma_learning.segmentation/1": "a BEV segmenter (train-cnn, train-ssl)",
}
_ZIP_MAGIC = b"PK\x03\x04"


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
    """torch.save of ``payload`` to ``path`` atomically: readers (and a writer killed at any
    point) see the previous file or the new one, whole. The temporary file beside it is named
    after this process, so two writers do not share one; those of writers that died are removed."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(path)
    tmp = _temporary_name(path, os.getpid())
    try:
        with open(tmp, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_directory(path.parent)
    return path


def _temporary_name(path: pathlib.Path, pid: int) -> pathlib.Path:
    return path.with_name(f".{path.name}.{pid}.tmp")


def _remove_stale_temporaries(path: pathlib.Path) -> None:
    """Removes the temporaries of ``path`` left by writers that were killed mid-save."""
    prefix = f".{path.name}."
    for tmp in path.parent.glob(f"{prefix}*.tmp"):
        pid = tmp.name[len(prefix) : -len(".tmp")]
        if pid.isdigit() and not _process_exists(int(pid)):
            tmp.unlink(missing_ok=True)


def _process_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _fsync_directory(directory: pathlib.Path) -> None:
    """Makes the rename durable; some file systems cannot fsync a directory, which is no error."""
    try:
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def archive_problem(path: pathlib.Path) -> str | None:
    """What is wrong with ``path`` as a torch.save zip archive, or None when it is a whole one.
    Sizes and offsets in the zip directory are checked against the file's size before any
    entry is read."""
    size = path.stat().st_size
    if size == 0:
        return "the file is empty (0 bytes)"
    with open(path, "rb") as f:
        start = f.read(len(_ZIP_MAGIC))
    if start != _ZIP_MAGIC:
        return (
            f"not a PyTorch checkpoint: it does not begin as the zip archive torch.save writes "
            f"(first bytes {start!r}; random bytes or another kind of file?)"
        )
    try:
        with zipfile.ZipFile(path) as archive:
            entries = archive.infolist()
            names = {e.filename for e in entries}
            if not any(name.endswith("/data.pkl") for name in names):
                return "a zip archive without the data.pkl of a torch.save file"
            for e in entries:
                if e.header_offset + e.compress_size > size:
                    return f"entry {e.filename} claims {e.compress_size} bytes beyond the end of the file (truncated?)"
            # Reads every entry and checks its CRC-32 (torch.save writes them unless told not to).
            bad = archive.testzip()
            if bad is not None:
                return f"entry {bad} does not match its CRC-32 (corrupt file)"
    except zipfile.BadZipFile:
        return "truncated or corrupt: the zip directory that ends a torch.save file is missing or unreadable"
    except (EOFError, OSError, ValueError, NotImplementedError) as err:
        return f"truncated or corrupt zip archive ({type(err).__name__}: {err})"
    return None


def _format_name(fmt: object) -> str:
    return f"{fmt} checkpoint, {KNOWN_FORMATS[fmt]}" if fmt in KNOWN_FORMATS else f"{fmt!r} checkpoint"


def error_summary(err: BaseException, limit: int = 300) -> str:
    """One line of an error from torch. Its weights-only refusal is mostly advice (to load
    unsafely, which is not ours to give) around one line that says what was refused; a
    state_dict mismatch lists every key."""
    text = str(err)
    marker = "WeightsUnpickler error:"
    if marker in text:
        rest = [line.strip() for line in text.split(marker, 1)[1].splitlines() if line.strip()]
        detail = rest[0].split(". ")[0] if rest else "refused"
        return f"weights-only loading refused it: {detail}"
    text = " ".join(line.strip() for line in text.splitlines() if line.strip()) or type(err).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_payload(
    path: str | os.PathLike,
    expected_format: str = FORMAT,
    error: type[Exception] | None = None,
    what: str = "checkpoint",
) -> dict:
    """The tensors-only payload in ``path``, of ``expected_format``. Raises ``error``
    (CheckpointError by default) naming the path and what is wrong for a missing, empty,
    truncated, corrupt or random file, and for a checkpoint of another kind."""
    error = error or CheckpointError
    path = pathlib.Path(path)
    if not path.is_file():
        raise error(f"no {what} at {path}")
    try:
        problem = archive_problem(path)
    except OSError as err:
        raise error(f"{path}: cannot read the {what}: {err}") from err
    if problem is not None:
        raise error(f"{path} is not a readable {what}: {problem}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # a whole archive whose pickle is refused fails in many ways; all mean the same
        raise error(f"{path} is not a readable {what}: torch.load failed ({error_summary(err)})") from err
    expected = f"{path} is not an {expected_format} checkpoint"
    if not isinstance(payload, dict):
        raise error(f"{expected}: it is a PyTorch file holding a {type(payload).__name__}")
    found = payload.get("format")
    if found is None:
        raise error(f"{expected}: it is a PyTorch file without a 'format' entry (a bare state_dict?)")
    if found != expected_format:
        raise error(f"{expected}: it is an {_format_name(found)}")
    return payload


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
    """The classifier in ``path``. Raises CheckpointError for a missing, truncated, corrupt or
    foreign file (a segmenter's included), naming the path and what is wrong."""
    path = pathlib.Path(path)
    payload = read_payload(path)
    try:
        config = model_config_from_dict(payload["model_kind"], payload["model_config"])
        names = tuple(payload["feature_names"])
        classes = tuple(payload["class_names"])
        model = build_model(payload["model_kind"], config, len(names), len(classes))
        model.load_state_dict(payload["state_dict"])
        normalization = Normalization.from_dict(payload["normalization"])
        window = int(payload["window"])
    except (KeyError, ValueError, TypeError, AttributeError, RuntimeError) as err:
        raise CheckpointError(f"{path}: inconsistent checkpoint: {error_summary(err)}") from err
    model.eval()
    return MobilityClassifier(model, normalization, names, classes, window, payload.get("meta", {}))
