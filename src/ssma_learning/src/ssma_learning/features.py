"""Per-sample proprioceptive features, windows of them, and their normalisation. ROS-free.

The simulator preset is the paper's 9 features per time step (section II.D: "9
features representing inertial readings"). The paper does not list them; ours:

- ``ax ay az`` (m/s^2) and ``wx wy wz`` (rad/s): sensor_msgs/Imu linear_acceleration
  and angular_velocity in the body frame: the vibration and the motion;
- ``pitch`` (rad, from the IMU orientation): the slope being climbed, what a torque
  No-Go (eq. 2) depends on. Roll is left out: no label condition depends on it;
- ``accelerator`` ([0, 1]) and ``motor_torque`` (N m) from ssma_msgs/VehicleState,
  held onto the IMU stamps: the labels are defined by them (eq. 2-5), and medium
  against high mobility cannot be told from inertia alone.

Any other set can be named in config/learning.yaml ``sim_features.names`` from
``SIM_FEATURES``. Real logs in the BorealTC layout have their own columns (csv_logs).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import numpy as np

ArrayMap = Mapping[str, np.ndarray]


def roll_pitch(orientation_xyzw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (rad, REP 103 x forward / z up: pitch > 0 is nose down) of unit
    quaternions given as (n, 4) arrays x, y, z, w (geometry_msgs/Quaternion order)."""
    q = np.asarray(orientation_xyzw, dtype=float).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def _imu(field: str, axis: int) -> Callable[[ArrayMap, ArrayMap], np.ndarray]:
    return lambda imu, state: np.asarray(imu[field], dtype=float)[:, axis]


def _state(field: str, reduce_wheels: bool = False) -> Callable[[ArrayMap, ArrayMap], np.ndarray]:
    def get(imu: ArrayMap, state: ArrayMap) -> np.ndarray:
        values = np.asarray(state[field], dtype=float)
        return np.mean(np.abs(values), axis=1) if reduce_wheels else values

    return get


#: Feature name -> f(imu, state) giving one value per IMU sample. ``imu`` holds
#: sensor_msgs/Imu fields (linear_acceleration and angular_velocity (n, 3), orientation
#: (n, 4) x y z w); ``state`` holds ssma_msgs/VehicleState fields already on the IMU stamps.
SIM_FEATURES: dict[str, Callable[[ArrayMap, ArrayMap], np.ndarray]] = {
    "ax": _imu("linear_acceleration", 0),
    "ay": _imu("linear_acceleration", 1),
    "az": _imu("linear_acceleration", 2),
    "wx": _imu("angular_velocity", 0),
    "wy": _imu("angular_velocity", 1),
    "wz": _imu("angular_velocity", 2),
    "roll": lambda imu, state: roll_pitch(imu["orientation"])[0],
    "pitch": lambda imu, state: roll_pitch(imu["orientation"])[1],
    "accelerator": _state("accelerator"),
    "motor_torque": _state("motor_torque"),
    "motor_current": _state("motor_current"),
    "speed": _state("speed"),
    "wheel_rpm": _state("wheel_rpm", reduce_wheels=True),
}

#: VehicleState fields that are controller outputs (held); the others are interpolated.
HELD_STATE_FIELDS = frozenset({"accelerator", "direction", "brake", "motor_torque", "steering_angle"})


@dataclasses.dataclass(frozen=True)
class SimFeatureConfig:
    """Features of the simulator datasets; config/learning.yaml ``sim_features:`` overrides."""

    names: tuple[str, ...] = ("ax", "ay", "az", "wx", "wy", "wz", "pitch", "accelerator", "motor_torque")
    #: s of history before each labeler window that the classifier also sees: eq. 1
    #: compares a window with the one w before it, so a window alone cannot tell a drop
    context: float = 0.0
    #: Hz of the feature time base (the IMU's nominal rate)
    rate: float = 100.0

    def __post_init__(self) -> None:
        if not self.context >= 0.0:
            raise ValueError(f"context must be >= 0 s, got {self.context}")
        if not self.rate > 0.0:
            raise ValueError(f"rate must be > 0 Hz, got {self.rate}")
        unknown = [n for n in self.names if n not in SIM_FEATURES]
        if unknown:
            raise ValueError(f"unknown features {unknown}; known: {sorted(SIM_FEATURES)}")
        if not self.names:
            raise ValueError("names must list at least one feature")


def sim_features(imu: ArrayMap, state: ArrayMap, names: tuple[str, ...]) -> np.ndarray:
    """(n, len(names)) float32 features, one row per IMU sample."""
    columns = [SIM_FEATURES[name](imu, state) for name in names]
    return np.stack(columns, axis=1).astype(np.float32)


def sliding_windows(values: np.ndarray, length: int, stride: int) -> np.ndarray:
    """(k, length, F) windows of (n, F) ``values`` every ``stride`` samples (a copy)."""
    n = values.shape[0]
    if length <= 0 or stride <= 0:
        raise ValueError(f"length and stride must be > 0, got {length}, {stride}")
    starts = np.arange(0, n - length + 1, stride)
    if starts.size == 0:
        return np.zeros((0, length, values.shape[1]), dtype=values.dtype)
    return np.stack([values[s : s + length] for s in starts])


@dataclasses.dataclass(frozen=True)
class Normalization:
    """Per-feature mean and standard deviation; ``apply`` gives zero mean, unit variance."""

    mean: np.ndarray  #: (F,)
    std: np.ndarray  #: (F,), floored so that a constant feature stays finite

    @classmethod
    def fit(cls, samples: np.ndarray, min_std: float = 1e-6) -> Normalization:
        """Statistics over every sample of ``samples`` (shape (..., F))."""
        flat = np.asarray(samples, dtype=np.float64).reshape(-1, samples.shape[-1])
        if flat.shape[0] == 0:
            raise ValueError("cannot fit a normalisation to no samples")
        return cls(mean=flat.mean(axis=0), std=np.maximum(flat.std(axis=0), min_std))

    def apply(self, samples: np.ndarray) -> np.ndarray:
        return ((samples - self.mean) / self.std).astype(np.float32)

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": [float(v) for v in self.mean], "std": [float(v) for v in self.std]}

    @classmethod
    def from_dict(cls, data: Mapping[str, list[float]]) -> Normalization:
        mean = np.asarray(data["mean"], dtype=np.float64)
        std = np.asarray(data["std"], dtype=np.float64)
        if mean.shape != std.shape or mean.ndim != 1:
            raise ValueError(f"normalisation mean {mean.shape} and std {std.shape} do not match")
        return cls(mean=mean, std=std)
