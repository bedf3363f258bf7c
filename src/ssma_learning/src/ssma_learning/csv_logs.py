"""Real proprioceptive logs in the BorealTC layout. ROS-free.

Layout: one folder per class; each run is a pair ``imu_XX.csv`` (``time`` plus the IMU
columns, e.g. ``wx,wy,wz,ax,ay,az``) and ``pro_XX.csv`` (``time`` plus the wheel side,
e.g. ``curL,curR,velL,velR``). Columns are found by their header names and rates from
the time column, so another dataset in this layout with other column orders and rates
reads unchanged. The label of a run is its folder (no labeler).

Each run is put on one uniform time base: the dataset's rate (``rate``, or the median
IMU rate over the runs) over the span both files cover. The IMU is interpolated
linearly onto it (the identity at its own rate); the wheel side (about 6.5 Hz in
BorealTC) too by default (``pro_resampling: linear``: current and wheel speed change
smoothly, and hold would add a 0.15 s staircase), or held (``hold``, causal).

A run that lacks either file is skipped with a message (BorealTC's MIXED holds only a
wheel file); a file that cannot be parsed (corrupt, truncated, a missing column,
non-increasing or non-finite times) is reported with its path and the run skipped; the
rest is read.
"""

from __future__ import annotations

import dataclasses
import pathlib
import re
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from ssma_learning.timebase import check_times, interpolate, resample, sample_rate

_RUN_FILE = re.compile(r"^(imu|pro)_(\w+)\.csv$")


class CsvError(ValueError):
    """A CSV file that cannot be used: ``path`` and ``reason``; the message is "path: reason"."""

    def __init__(self, path: pathlib.Path | str, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = str(path)
        self.reason = reason


@dataclasses.dataclass(frozen=True)
class CsvConfig:
    """How to read a BorealTC-layout dataset; config/learning.yaml ``csv:`` overrides."""

    imu_columns: tuple[str, ...] = ("wx", "wy", "wz", "ax", "ay", "az")
    pro_columns: tuple[str, ...] = ("curL", "curR", "velL", "velR")
    time_column: str = "time"
    pro_resampling: str = "linear"  #: "linear" or "hold", onto the IMU time base
    rate: float = 0.0  #: Hz of the common time base; 0: the median IMU rate of the runs

    def __post_init__(self) -> None:
        if self.pro_resampling not in ("linear", "hold"):
            raise ValueError(f"pro_resampling must be 'linear' or 'hold', got {self.pro_resampling!r}")
        if self.rate < 0:
            raise ValueError(f"rate must be >= 0, got {self.rate}")

    @property
    def feature_names(self) -> tuple[str, ...]:
        return (*self.imu_columns, *self.pro_columns)


@dataclasses.dataclass(frozen=True)
class Run:
    label: int  #: index into the dataset's class names
    name: str  #: "<CLASS>/<XX>"
    t: np.ndarray  #: (n,) s, uniform at the dataset's rate
    features: np.ndarray  #: (n, F) float32, the config's feature_names


@dataclasses.dataclass(frozen=True)
class CsvDataset:
    runs: list[Run]
    class_names: tuple[str, ...]
    feature_names: tuple[str, ...]
    rate: float  #: Hz of every run's time base
    skipped: list[tuple[str, str]]  #: (path, why)


def read_columns(path: pathlib.Path, names: tuple[str, ...], time_column: str) -> tuple[np.ndarray, np.ndarray]:
    """(time (n,), values (n, len(names))) of the CSV at ``path``, columns by header name."""
    try:
        with open(path) as f:
            header = [h.strip() for h in f.readline().strip().split(",")]
            data = np.loadtxt(f, delimiter=",", ndmin=2, dtype=np.float64)
    except (OSError, UnicodeDecodeError) as err:
        raise CsvError(path, str(err)) from err
    except ValueError as err:
        raise CsvError(path, f"corrupt or truncated: {err}") from err
    missing = [n for n in (time_column, *names) if n not in header]
    if missing:
        raise CsvError(path, f"no column {', '.join(missing)} (header: {','.join(header)})")
    if data.shape[0] < 2:
        raise CsvError(path, "fewer than two rows")
    if data.shape[1] != len(header):
        raise CsvError(path, f"{data.shape[1]} values a row, the header names {len(header)}")
    if not np.all(np.isfinite(data)):
        raise CsvError(path, "non-finite values")
    t = data[:, header.index(time_column)]
    try:
        check_times(t, time_column)
    except ValueError as err:
        raise CsvError(path, str(err)) from err
    return t, data[:, [header.index(n) for n in names]]


def find_runs(root: pathlib.Path) -> tuple[list[tuple[str, str, pathlib.Path, pathlib.Path]], list[tuple[str, str]]]:
    """Complete runs (class, run id, imu path, pro path) under ``root``, sorted, and the
    (path, why) of the incomplete ones."""
    runs, skipped = [], []
    for class_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        files: dict[str, dict[str, pathlib.Path]] = {}
        for path in class_dir.iterdir():
            match = _RUN_FILE.match(path.name)
            if match:
                files.setdefault(match.group(2), {})[match.group(1)] = path
        for run_id in sorted(files):
            pair = files[run_id]
            if "imu" in pair and "pro" in pair:
                runs.append((class_dir.name, run_id, pair["imu"], pair["pro"]))
            else:
                have = next(iter(pair.values()))
                lacking = "imu" if "imu" not in pair else "pro"
                skipped.append((str(have), f"no {lacking}_{run_id}.csv beside it"))
    return runs, skipped


def read_csv_dataset(
    root: str | pathlib.Path,
    config: CsvConfig | None = None,
    log: Callable[[str], None] = print,
) -> CsvDataset:
    """Every complete, readable run under ``root``; classes are the folders that keep a run."""
    config = config or CsvConfig()
    root = pathlib.Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"no dataset folder {root}")
    found, skipped = find_runs(root)
    raw = []
    for class_name, run_id, imu_path, pro_path in tqdm(found, desc="csv runs", unit="run"):
        try:
            t_imu, imu = read_columns(imu_path, config.imu_columns, config.time_column)
            t_pro, pro = read_columns(pro_path, config.pro_columns, config.time_column)
        except CsvError as err:
            skipped.append((err.path, err.reason))
            continue
        if min(t_imu[-1], t_pro[-1]) <= max(t_imu[0], t_pro[0]):
            skipped.append((str(imu_path), f"does not overlap {pro_path.name} in time"))
            continue
        raw.append((class_name, run_id, t_imu, imu, t_pro, pro))
    for path, why in skipped:
        log(f"skipping {path}: {why}")
    if not raw:
        raise ValueError(f"no complete, readable run under {root}")

    # The median period of float time stamps is off by ~1e-12: keep 6 significant digits.
    rate = config.rate or float(f"{np.median([sample_rate(r[2]) for r in raw]):.6g}")
    class_names = tuple(sorted({r[0] for r in raw}))
    runs = []
    for class_name, run_id, t_imu, imu, t_pro, pro in raw:
        t0, t1 = max(t_imu[0], t_pro[0]), min(t_imu[-1], t_pro[-1])
        t = t0 + np.arange(int(np.floor((t1 - t0) * rate + 1e-6)) + 1) / rate
        x = np.concatenate(
            [interpolate(t_imu, imu, t), resample(t_pro, pro, t, config.pro_resampling)],
            axis=1,
        )
        runs.append(Run(class_names.index(class_name), f"{class_name}/{run_id}", t, x.astype(np.float32)))
    return CsvDataset(runs, class_names, config.feature_names, rate, skipped)
