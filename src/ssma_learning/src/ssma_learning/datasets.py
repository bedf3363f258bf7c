"""Simulator datasets: labeled windows of proprioceptive features, built from arrays. ROS-free.

A bag reader (ssma_learning/ros/, later) only extracts arrays: a ``SimSource`` whose
``load`` returns ``SimArrays``. ``build_sim_windows`` labels one stream with the Go/No-Go
labeler and cuts the features into the labeler's windows; ``build_sim_dataset`` does it
for many sources, skips (and reports) the ones that fail to load, and writes:

- ``<source>.npz`` per source: features (N, T, F) float32, mobility, cause, start, end;
- ``dataset.json``: feature and class names, the window, normalisation statistics
  (mean/std per feature over every window), the labeler and feature configs and their
  hash, and per source its name, group (world), seed and class counts; skipped sources.

Time base: features are sampled on a uniform grid at ``rate`` (the IMU's nominal rate)
starting at each window's start, so every window has T = window x rate rows. IMU
channels and physical state fields are interpolated linearly onto it; controller
outputs (features.HELD_STATE_FIELDS) are held.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import pathlib
from collections.abc import Callable, Iterable, Mapping

import numpy as np
from tqdm import tqdm

from ssma_learning.config import config_hash
from ssma_learning.features import HELD_STATE_FIELDS, Normalization, SimFeatureConfig, sim_features
from ssma_learning.labeling import GoNoGoLabeler, LabelerConfig, Mobility
from ssma_learning.timebase import check_times, interpolate, resample

SIM_CLASS_NAMES = tuple(m.name.lower() for m in Mobility)  # ("low", "medium", "high")
DATASET_FILE = "dataset.json"


@dataclasses.dataclass(frozen=True)
class SimArrays:
    """One recorded stream as arrays. ``imu``: sensor_msgs/Imu fields linear_acceleration,
    angular_velocity (n, 3) and orientation (n, 4, x y z w) at ``t_imu``; ``state``:
    ssma_msgs/VehicleState fields by name (accelerator, motor_torque, wheel_rpm (m, 4), ...)
    at ``t_state``. Times in s."""

    t_imu: np.ndarray
    imu: Mapping[str, np.ndarray]
    t_state: np.ndarray
    state: Mapping[str, np.ndarray]


@dataclasses.dataclass(frozen=True)
class SimSource:
    """A stream to build: ``load`` returns its arrays or raises (a corrupt bag)."""

    name: str  #: unique, a file name stem (e.g. the bag's)
    load: Callable[[], SimArrays]
    group: str = ""  #: held out together, e.g. the world
    seed: int | None = None  #: the world's / run's seed, for the metadata
    path: str = ""  #: where it came from, for the metadata and messages


@dataclasses.dataclass(frozen=True)
class SimWindows:
    features: np.ndarray  #: (N, T, F) float32
    mobility: np.ndarray  #: (N,) int64, Mobility
    cause: np.ndarray  #: (N,) int64, Cause
    start: np.ndarray  #: (N,) s
    end: np.ndarray  #: (N,) s


@dataclasses.dataclass(frozen=True)
class SimDataset:
    features: np.ndarray  #: (N, T, F) float32, not normalised
    labels: np.ndarray  #: (N,) int64 mobility
    groups: np.ndarray  #: (N,) str, the source's group (its name when it has none)
    feature_names: tuple[str, ...]
    class_names: tuple[str, ...]
    normalization: Normalization
    meta: dict


def wheel_surface_speed(wheel_rpm: np.ndarray, wheel_radius: float) -> np.ndarray:
    """m/s, mean over the wheels of |rpm| x 2 pi r / 60."""
    rpm = np.abs(np.asarray(wheel_rpm, dtype=float))
    rpm = rpm.mean(axis=1) if rpm.ndim == 2 else rpm
    return rpm * 2.0 * np.pi * wheel_radius / 60.0


def window_features(
    arrays: SimArrays,
    features: SimFeatureConfig,
    starts: np.ndarray,
    window: int,
    rate: float,
) -> np.ndarray:
    """(N, window, F) float32: the features of the windows that start at ``starts`` (s),
    ``window`` samples at ``rate`` Hz each. The offline builder and an online node share
    this, so that a window is the same either way."""
    t_imu = check_times(arrays.t_imu, "t_imu")
    t_state = check_times(arrays.t_state, "t_state")
    needed = {name for name in features.names if name in arrays.state}
    state_on_imu = {
        name: resample(t_state, arrays.state[name], t_imu, "hold" if name in HELD_STATE_FIELDS else "linear")
        for name in needed
    }
    per_sample = sim_features(arrays.imu, state_on_imu, features.names)
    starts = np.asarray(starts, dtype=float).reshape(-1)
    grid = starts[:, None] + np.arange(window)[None, :] / rate
    x = interpolate(t_imu, per_sample, grid.ravel())
    return x.reshape(starts.size, window, len(features.names)).astype(np.float32)


def build_sim_windows(
    arrays: SimArrays,
    labeler: GoNoGoLabeler,
    features: SimFeatureConfig,
    rate: float,
    wheel_radius: float = 0.0,
) -> SimWindows:
    """The labeled windows of one stream. ``rate`` (Hz) is the feature time base; each
    window's features start ``features.context`` s before it (windows without that much
    history are left out);
    ``wheel_radius`` (m, > 0) passes the wheel speed to the labeler's wheel-spin rule."""
    state = arrays.state
    wheel = None
    if wheel_radius > 0 and "wheel_rpm" in state:
        wheel = wheel_surface_speed(state["wheel_rpm"], wheel_radius)
    accel = np.asarray(arrays.imu["linear_acceleration"], dtype=float)
    result = labeler.label(
        arrays.t_imu, accel[:, 2], arrays.t_state, state["accelerator"], state["motor_torque"], wheel
    )
    windows = result.windows
    keep = np.flatnonzero(windows.valid & (windows.start - features.context >= arrays.t_imu[0] - 0.5 / rate))
    length = int(round((labeler.config.window + features.context) * rate))
    return SimWindows(
        features=window_features(arrays, features, windows.start[keep] - features.context, length, rate),
        mobility=windows.mobility[keep].astype(np.int64),
        cause=windows.cause[keep].astype(np.int64),
        start=windows.start[keep],
        end=windows.end[keep],
    )


def build_sim_dataset(
    sources: Iterable[SimSource],
    out_dir: str | pathlib.Path,
    labeler_config: LabelerConfig,
    feature_config: SimFeatureConfig,
    rate: float | None = None,
    wheel_radius: float = 0.0,
    log: Callable[[str], None] = print,
) -> dict:
    """Builds every source into ``out_dir``; returns the metadata written to dataset.json.
    A source whose ``load`` or build raises OSError, ValueError, KeyError or
    RuntimeError (a reader's error for a corrupt or truncated bag, e.g.
    ros.bag_source.BagReadError) is reported by name and path and skipped."""
    rate = feature_config.rate if rate is None else rate
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    labeler = GoNoGoLabeler(labeler_config)
    sources = list(sources)
    built, skipped, all_features = [], [], []
    for source in tqdm(sources, desc="dataset", unit="source"):
        try:
            windows = build_sim_windows(source.load(), labeler, feature_config, rate, wheel_radius)
        except (OSError, ValueError, KeyError, RuntimeError) as err:
            log(f"skipping {source.name} ({source.path or 'no path'}): {err}")
            skipped.append({"name": source.name, "path": source.path, "error": str(err)})
            continue
        np.savez_compressed(
            out / f"{source.name}.npz",
            features=windows.features,
            mobility=windows.mobility,
            cause=windows.cause,
            start=windows.start,
            end=windows.end,
        )
        counts = np.bincount(windows.mobility, minlength=len(SIM_CLASS_NAMES))
        built.append(
            {
                "name": source.name,
                "file": f"{source.name}.npz",
                "group": source.group or source.name,
                "seed": source.seed,
                "path": source.path,
                "windows": int(windows.mobility.size),
                "class_counts": {c: int(n) for c, n in zip(SIM_CLASS_NAMES, counts, strict=True)},
            }
        )
        if windows.mobility.size:
            all_features.append(windows.features)
    if not all_features:
        raise ValueError(f"no windows built into {out} ({len(skipped)} of {len(sources)} sources skipped)")
    meta = {
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "feature_names": list(feature_config.names),
        "class_names": list(SIM_CLASS_NAMES),
        "rate": rate,
        "window": labeler_config.window,
        "context": feature_config.context,
        "hop": labeler_config.hop,
        "wheel_radius": wheel_radius,
        "labeler": dataclasses.asdict(labeler_config),
        "sim_features": dataclasses.asdict(feature_config),
        "config_hash": config_hash(labeler_config, feature_config),
        "normalization": Normalization.fit(np.concatenate(all_features)).to_dict(),
        "sources": built,
        "skipped": skipped,
    }
    (out / DATASET_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    return meta


def load_sim_dataset(directory: str | pathlib.Path) -> SimDataset:
    """The dataset ``build_sim_dataset`` wrote. Raises ValueError naming a missing or bad file."""
    directory = pathlib.Path(directory)
    meta_path = directory / DATASET_FILE
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read {meta_path}: {err}") from err
    features, labels, groups = [], [], []
    for source in meta["sources"]:
        path = directory / source["file"]
        try:
            with np.load(path) as data:
                x, y = data["features"], data["mobility"]
        except (OSError, KeyError, ValueError) as err:
            raise ValueError(f"cannot read {path}: {err}") from err
        features.append(x)
        labels.append(y)
        groups.append(np.full(y.size, source["group"], dtype=object))
    return SimDataset(
        features=np.concatenate(features),
        labels=np.concatenate(labels).astype(np.int64),
        groups=np.concatenate(groups),
        feature_names=tuple(meta["feature_names"]),
        class_names=tuple(meta["class_names"]),
        normalization=Normalization.from_dict(meta["normalization"]),
        meta=meta,
    )
