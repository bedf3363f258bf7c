"""The vehicle's geometry that the learning side needs, read from config/vehicle.yaml (the
simulator's TRACER X description, ssma_sim's VehicleConfig): its footprint, under which the
proprioceptive labels are painted and the ground truth is read, and its wheel radius, the
height of base_link (the axle) above flat ground. Every Python default of these derives from
``VEHICLE``; map_node's footprint defaults are checked against the same file (ssma_map's
test_config.cpp). For another robot, edit config/vehicle.yaml (or pass the options).
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

from ssma_learning.config import ConfigError, load_yaml



@dataclasses.dataclass(frozen=True)
class VehicleGeometry:
    length: float  #: m, bumper to bumper: the footprint along x, centred on base_link
    width: float  #: m: the footprint along y
    wheel_radius: float  #: m: base_link (axle height) above flat ground

    @property
    def ground_z(self) -> float:
        """m: flat ground's z in base_link."""
        return -self.wheel_radius


def vehicle_config_path() -> pathlib.Path:
    """config/vehicle.yaml of the repository ($SSMA_ROOT, else this package's checkout)."""
    env = os.environ.get("SSMA_ROOT")
    root = pathlib.Path(env) if env else pathlib.Path(__file__).resolve().parents[4]
    return root / "config" / "vehicle.yaml"


def load_vehicle(path: str | os.PathLike | None = None) -> VehicleGeometry:
    """The geometry in ``path`` (default ``vehicle_config_path()``); ConfigError naming the file
    or the key when it is missing or not a positive number."""
    path = pathlib.Path(path) if path is not None else vehicle_config_path()
    if not path.is_file():
        raise ConfigError(f"{path}: no vehicle description (set SSMA_ROOT to the repository)")
    data = load_yaml(path)
    values = {}
    for f in dataclasses.fields(VehicleGeometry):
        v = data.get(f.name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise ConfigError(f"{path}: {f.name} must be a number > 0, got {v!r}")
        values[f.name] = float(v)
    return VehicleGeometry(**values)


#: The vehicle of config/vehicle.yaml.
VEHICLE = load_vehicle()
