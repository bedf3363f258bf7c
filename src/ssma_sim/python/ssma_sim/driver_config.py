"""Parameters of the random-goal driver (:class:`ssma_sim.driver.RandomGoalDriver`) and of
driver_node's ROS layer, and how driver_node assembles both from its private parameters
and the simulator's. Imported through :mod:`ssma_sim.driver`, which re-exports them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

from ssma_sim.params import ConfigError, load_config, require


@dataclasses.dataclass(frozen=True)
class DriverConfig:
    """Parameters of :class:`RandomGoalDriver`. The defaults live here only."""

    seed: int = 1  #: seed of the goal generator
    world_size_x: float = 100.0  #: m, world extent along x, centred on the origin
    world_size_y: float = 100.0  #: m, world extent along y
    wheelbase: float = 0.90  #: m, of the vehicle (pure pursuit)
    max_steering_angle: float = 0.50  #: rad, front-axle steering limit
    max_speed: float = 3.0  #: m/s, the most the vehicle's speed controller accepts

    goal_margin: float = 8.0  #: m kept between goals and the world's edge
    goal_min_distance: float = 15.0  #: m, nearest a new goal may be
    goal_max_distance: float = 45.0  #: m, farthest a new goal may be
    goal_attempts: int = 200  #: random draws to find a goal within those distances
    goal_tolerance: float = 2.0  #: m, a goal this close is reached
    goal_timeout: float = 90.0  #: s spent on a goal before a new one is picked

    cruise_speed: float = 1.5  #: m/s on a straight line
    turn_speed_fraction: float = 0.5  #: fraction of cruise_speed kept at full lock
    lookahead: float = 3.0  #: m, pure-pursuit lookahead along the line to the goal
    avoid_clearance: float = 1.0  #: m from an obstacle's cell to the vehicle's centre line
    avoid_horizon: float = 5.0  #: m of each steering arc checked for obstacles
    avoid_arcs: int = 15  #: steering angles tried, evenly from -max to +max
    #: m: when even the freest arc runs into the clearance this near, the vehicle backs off
    #: (reverses, wheels turned the other way: a three-point turn) until an arc is free for
    #: ``avoid_resume`` m. Without it, in a dense forest it drove on along the freest arc into
    #: the tree (0.35-0.41 m from the centre in 4 of 14 forest rostest runs). 0: off.
    avoid_backoff: float = 1.0
    avoid_resume: float = 2.0  #: m of free arc ahead that ends a back-off
    backoff_speed: float = 0.5  #: m/s, reversing while backing off

    stuck_min_command: float = 0.3  #: m/s, commanded speed that should move it
    stuck_max_speed: float = 0.1  #: m/s, |speed| below which the vehicle is not moving
    stuck_time: float = 1.5  #: s of commanded but not moving: stuck

    tooth_period: float = 1.0  #: s, one accelerator ramp from 0 to recovery_accelerator
    teeth_per_direction: int = 3  #: sawtooth ramps before the direction changes
    recovery_accelerator: float = 1.0  #: accelerator [0, 1] at the top of a ramp
    free_speed: float = 0.3  #: m/s, |speed| above which the vehicle moves freely
    free_time: float = 1.0  #: s of moving freely that ends a recovery
    recovery_timeout: float = 12.0  #: s of recovery before the driver gives up the goal (two forward-reverse cycles)
    resets_after_giveups: int = 1  #: consecutive give-ups that ask for a vehicle reset

    def __post_init__(self) -> None:
        for name in (
            "world_size_x",
            "world_size_y",
            "wheelbase",
            "max_steering_angle",
            "max_speed",
            "goal_min_distance",
            "goal_tolerance",
            "goal_timeout",
            "cruise_speed",
            "turn_speed_fraction",
            "lookahead",
            "avoid_clearance",
            "avoid_horizon",
            "avoid_arcs",
            "avoid_resume",
            "backoff_speed",
            "stuck_max_speed",
            "stuck_time",
            "tooth_period",
            "recovery_accelerator",
            "free_speed",
            "free_time",
            "recovery_timeout",
            "goal_attempts",
            "teeth_per_direction",
            "resets_after_giveups",
        ):
            require(name, getattr(self, name) > 0, "must be > 0")
        require("goal_margin", self.goal_margin >= 0, "must be >= 0")
        require("stuck_min_command", self.stuck_min_command >= 0, "must be >= 0")
        require("avoid_backoff", self.avoid_backoff >= 0, "must be >= 0")
        require(
            "max_steering_angle",
            self.max_steering_angle < math.pi / 2,
            "must be < pi/2",
        )
        require("turn_speed_fraction", self.turn_speed_fraction <= 1, "must be <= 1")
        require("recovery_accelerator", self.recovery_accelerator <= 1, "must be <= 1")
        require(
            "goal_max_distance",
            self.goal_max_distance > self.goal_min_distance,
            "must be > goal_min_distance",
        )
        half = min(self.world_size_x, self.world_size_y) / 2
        require("goal_margin", self.goal_margin < half, "leaves no room for goals")
        require("cruise_speed", self.cruise_speed <= self.max_speed, "must be <= max_speed")
        require(
            "stuck_min_command",
            self.stuck_min_command < self.cruise_speed * self.turn_speed_fraction,
            "must be below the slowest speed the driver commands "
            "(cruise_speed * turn_speed_fraction), or stuck is never detected in turns",
        )


@dataclasses.dataclass(frozen=True)
class DriverNodeConfig:
    """Parameters of driver_node's ROS layer; the rest of its private namespace is DriverConfig."""

    rate: float = 20.0  #: Hz of sim time at which cmd_drive is published
    reset_timeout: float = 10.0  #: s (wall) to wait for sim/reset_vehicle
    avoid_obstacles: bool = True  #: steer around the obstacle cells of ground_truth/terrain
    obstacles_timeout: float = 10.0  #: s (wall) to hold the vehicle until that grid arrives

    def __post_init__(self) -> None:
        require("rate", self.rate > 0, "must be > 0")
        require("reset_timeout", self.reset_timeout > 0, "must be > 0")
        require("obstacles_timeout", self.obstacles_timeout > 0, "must be > 0")


#: DriverConfig fields the simulator owns, and the parameters it keeps them in.
SIM_PARAMS = {
    "world_size_x": "/sim/world/size_x",
    "world_size_y": "/sim/world/size_y",
    "wheelbase": "/sim/vehicle/wheelbase",
    "max_steering_angle": "/sim/vehicle/max_steering_angle",
    "max_speed": "/sim/vehicle/max_speed",
}


def node_configs(private: Mapping[str, object], sim: Mapping[str, object]) -> tuple[DriverNodeConfig, DriverConfig]:
    """driver_node's configs from its private parameters and the simulator's.

    ``sim`` maps the names in SIM_PARAMS that exist to their values. A ConfigError
    names the parameter as the user sets it: ``~cruise_speed``, ``/sim/vehicle/wheelbase``.
    """
    node_keys = {f.name for f in dataclasses.fields(DriverNodeConfig)}
    node_values = {k: v for k, v in private.items() if k in node_keys}
    driver_values = {k: v for k, v in private.items() if k not in node_keys}
    for field, name in SIM_PARAMS.items():
        if field in driver_values:
            raise ConfigError("~" + field, f"comes from the simulator's {name}")
        if name not in sim:
            raise ConfigError(name, "missing (is the simulator launched?)")
        driver_values[field] = sim[name]
    try:
        return load_config(DriverNodeConfig, node_values), load_config(DriverConfig, driver_values)
    except ConfigError as error:
        raise ConfigError(SIM_PARAMS.get(error.key, "~" + error.key), error.reason) from None
