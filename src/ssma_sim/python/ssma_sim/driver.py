"""Random-goal driver for data collection: the ROS-free core of ``driver_node``.

The driver steers the vehicle between random goals (pure pursuit on the straight line
from where the goal was picked) and, when the vehicle is stuck, tries to free itself
the way the human driver of the paper's Fig. 8 does: sawtooth accelerator attempts in
RAW mode, then a change of direction, then forward again. Failing that it gives up on
the goal, and after a few consecutive give-ups it asks for the vehicle to be reset.

Given an :class:`ObstacleGrid` (the trees and rocks a human driver sees), the driver
checks the arc each steering angle would drive over the next ``avoid_horizon`` metres
and takes the free arc closest to pure pursuit's: it drives into mud, but not into a
tree. Goals are drawn off obstacles. Without a grid it drives straight lines.

Everything runs on the time passed to :meth:`RandomGoalDriver.step`; nothing reads a
clock, and one seed gives one sequence of goals.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping

import numpy as np

from ssma_sim.params import ConfigError, load_config, require

# Timers compare sums of float time steps; without a little slack a 25 s timeout
# sampled at 20 Hz fires one step late.
_TIME_EPS = 1e-9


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


class ControlTicks:
    """The driver's control instants, k * ``period`` of sim time, and the odometry each is
    computed from: tick t is served by the odometry sample stamped s with s <= t < s + T
    (T the odometry's period), the newest state at t. Serving each tick from a message the
    simulator published before it reached t lets a simulator in lockstep wait at t for the
    command of t, and the command depends on nothing but the messages: the same on any load.
    Ticks are counted in integers, so that 6000 of them do not drift off the sim's steps.
    """

    def __init__(self, period: float, odom_period: float):
        if not (period > 0 and odom_period > 0):
            raise ValueError(f"periods must be > 0, got {period} and {odom_period}")
        self.period = period
        self.odom_period = odom_period
        self._next = 1  # no command at t = 0: the sim has not stepped yet
        self._last_stamp = -math.inf

    def due(self, stamp: float) -> list[float]:
        """The ticks the odometry stamped ``stamp`` serves (in order; often none)."""
        eps = 1e-9
        if stamp < self._last_stamp - eps:
            raise TimeMovedBackwards(f"odometry at {stamp:.3f} s after {self._last_stamp:.3f} s")
        self._last_stamp = stamp
        first = max(self._next, math.ceil(stamp / self.period - eps))
        ticks = []
        k = first
        while k * self.period < stamp + self.odom_period - eps:
            ticks.append(k * self.period)
            k += 1
        self._next = max(self._next, k)
        return ticks


class TimeMovedBackwards(RuntimeError):
    """Sim time went back (a bag played in a loop, a simulator restarted)."""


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


class ObstacleGrid:
    """Cells the vehicle must not drive into, grown by a clearance.

    ``blocked`` is a (rows = y, cols = x) boolean array; cell (0, 0) has its lower
    corner at ``origin`` (m, map frame), cells are ``resolution`` m square; the
    layout of a nav_msgs/OccupancyGrid. Outside the grid counts as free.
    """

    def __init__(self, blocked: np.ndarray, origin: tuple[float, float], resolution: float, clearance: float):
        blocked = np.asarray(blocked, dtype=bool)
        if blocked.ndim != 2:
            raise ValueError(f"obstacle grid must be 2-D, got shape {blocked.shape}")
        if not resolution > 0:
            raise ValueError(f"obstacle grid resolution must be > 0, got {resolution}")
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)
        # Grow each blocked cell by a disc of the clearance (cell centres within it).
        reach = int(math.ceil(clearance / resolution))
        grown = blocked.copy()
        rows, cols = blocked.shape
        for dy in range(-reach, reach + 1):
            for dx in range(-reach, reach + 1):
                if (dx == 0 and dy == 0) or math.hypot(dx, dy) * resolution > clearance:
                    continue
                src = blocked[max(0, -dy) : rows - max(0, dy), max(0, -dx) : cols - max(0, dx)]
                grown[max(0, dy) : rows - max(0, -dy), max(0, dx) : cols - max(0, -dx)] |= src
        self.grown = grown

    def blocked_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether each point (m, map frame) lies in a grown obstacle cell."""
        ix = np.floor((np.asarray(x) - self.origin[0]) / self.resolution).astype(int)
        iy = np.floor((np.asarray(y) - self.origin[1]) / self.resolution).astype(int)
        rows, cols = self.grown.shape
        inside = (ix >= 0) & (ix < cols) & (iy >= 0) & (iy < rows)
        out = np.zeros(ix.shape, dtype=bool)
        out[inside] = self.grown[iy[inside], ix[inside]]
        return out


class DriveMode(enum.IntEnum):
    """How the vehicle reads a command (the values of ssma_msgs/DriveCommand.mode)."""

    SPEED = 0
    RAW = 1


class DriverState(enum.Enum):
    """What the driver is doing."""

    DRIVE = "DRIVE"  #: pure pursuit towards the goal, SPEED mode
    RECOVER_FORWARD = "RECOVER_FORWARD"  #: stuck: sawtooth accelerator, forward
    RECOVER_REVERSE = "RECOVER_REVERSE"  #: stuck: sawtooth accelerator, reverse
    RESET = "RESET"  #: gave up too often in a row: waiting for a vehicle reset


@dataclasses.dataclass(frozen=True)
class DriveCommand:
    """One command to the vehicle, field for field an ssma_msgs/DriveCommand."""

    mode: DriveMode
    speed: float = 0.0  #: m/s, signed; SPEED mode
    steering_angle: float = 0.0  #: rad, + left; both modes
    accelerator: float = 0.0  #: [0, 1]; RAW mode
    direction: int = 0  #: +1 forward, -1 reverse, 0 neutral; RAW mode
    brake: float = 0.0  #: [0, 1]; RAW mode


@dataclasses.dataclass(frozen=True)
class DriverOutput:
    """What one :meth:`RandomGoalDriver.step` decides."""

    command: DriveCommand
    state: DriverState
    goal: tuple[float, float] | None  #: m, in the map frame
    want_reset: bool = False  #: put the vehicle at a random free pose, then on_reset()


@dataclasses.dataclass
class DriverStats:
    """Counters since the driver started."""

    goals_reached: int = 0
    goals_timed_out: int = 0
    stuck_events: int = 0  #: times a recovery started
    recoveries: int = 0  #: recoveries that freed the vehicle
    blocked_steps: int = 0  #: steps where every steering arc ran into an obstacle
    backoff_steps: int = 0  #: steps reversing away from an obstacle ahead (avoid_backoff)
    giveups: int = 0  #: recoveries that timed out
    resets: int = 0  #: vehicle resets that succeeded
    resets_failed: int = 0


class RandomGoalDriver:
    """Drives between random goals and frees the vehicle when it is stuck."""

    def __init__(self, config: DriverConfig):
        self.config = config
        self.stats = DriverStats()
        self._rng = np.random.default_rng(config.seed)
        self._state = DriverState.DRIVE
        self._goal: tuple[float, float] | None = None
        self._line_start = (0.0, 0.0)  # the pursued line runs from here to the goal
        self._goal_since = 0.0
        self._slow_since: float | None = None  # DRIVE: commanded but not moving since
        self._recover_since = 0.0
        self._moving_since: float | None = None  # recovery: moving freely since
        self._held = (0.0, 1)  # recovery: accelerator and direction while moving freely
        self._consecutive_giveups = 0
        self._last_t: float | None = None
        self._obstacles: ObstacleGrid | None = None
        self._arcs = self._arc_points()
        self._backing = False  # DRIVE: backing off an obstacle ahead

    def set_obstacles(self, grid: ObstacleGrid | None) -> None:
        """The obstacles to steer around from now on (None: none)."""
        self._obstacles = grid

    def _arc_points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Candidate steering angles and points (vehicle frame, one row per angle) along their arcs."""
        c = self.config
        angles = np.linspace(-c.max_steering_angle, c.max_steering_angle, c.avoid_arcs)
        points = [_arc(float(a), c.wheelbase, c.avoid_horizon) for a in angles]
        return angles, np.array([p[0] for p in points]), np.array([p[1] for p in points])

    def _avoid(self, x: float, y: float, yaw: float, wanted: float) -> tuple[float, float]:
        """The steering angle closest to ``wanted`` whose arc is free of obstacles, and the m
        of that arc that are free (inf: all of the horizon).

        ``wanted`` itself when its arc is free or there is no grid. When no arc is free
        for the whole horizon (next to a tree) the one that stays free longest wins.
        """
        grid = self._obstacles
        if grid is None:
            return wanted, math.inf
        c = self.config
        wx, wy = _arc(wanted, c.wheelbase, c.avoid_horizon)
        angles, px, py = self._arcs
        angles = np.concatenate([[wanted], angles])
        px, py = np.vstack([wx, px]), np.vstack([wy, py])
        cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
        blocked = grid.blocked_at(x + cos_yaw * px - sin_yaw * py, y + sin_yaw * px + cos_yaw * py)
        # Points free before the first blocked one (all of them when none is blocked).
        free = np.where(blocked.any(axis=1), blocked.argmax(axis=1), blocked.shape[1])
        if free[0] == blocked.shape[1]:
            return wanted, math.inf
        free_m = math.inf
        if free.max() < blocked.shape[1]:
            self.stats.blocked_steps += 1
            free_m = 0.25 * float(free.max())  # arc points are 0.25 m apart (_arc)
        best = np.flatnonzero(free == free.max())
        return float(angles[best[np.argmin(np.abs(angles[best] - wanted))]]), free_m

    @property
    def state(self) -> DriverState:
        """The current state."""
        return self._state

    @property
    def goal(self) -> tuple[float, float] | None:
        """The current goal (m, map frame), None before the first step or after a reset."""
        return self._goal

    def step(self, t: float, x: float, y: float, yaw: float, speed: float) -> DriverOutput:
        """Decide the command for sim time ``t`` (s) from the ground-truth pose.

        ``x``, ``y`` (m) and ``yaw`` (rad) are in the map frame, ``speed`` (m/s) is the
        signed forward speed. Times must not decrease from one call to the next.
        """
        if self._last_t is not None and t < self._last_t:
            raise ValueError(f"time went backwards: {t} after {self._last_t}")
        self._last_t = t
        if self._state is DriverState.RESET:
            return DriverOutput(DriveCommand(DriveMode.SPEED), self._state, self._goal, want_reset=True)
        if self._goal is None:
            self._new_goal(t, x, y)
        if self._state is DriverState.DRIVE:
            return self._drive(t, x, y, yaw, speed)
        return self._recover(t, x, y, yaw, speed)

    def on_reset(self, t: float, success: bool) -> None:
        """Tell the driver that the reset it asked for was done (or failed) at ``t``.

        A new goal is picked at the next step, from the pose after the reset.
        """
        if success:
            self.stats.resets += 1
        else:
            self.stats.resets_failed += 1
        self._consecutive_giveups = 0
        self._goal = None
        self._enter_drive()

    def _drive(self, t: float, x: float, y: float, yaw: float, speed: float) -> DriverOutput:
        c = self.config
        gx, gy = self._goal
        if math.hypot(gx - x, gy - y) <= c.goal_tolerance:
            self.stats.goals_reached += 1
            self._consecutive_giveups = 0
            self._new_goal(t, x, y)
        elif _elapsed(t, self._goal_since, c.goal_timeout):
            self.stats.goals_timed_out += 1
            self._new_goal(t, x, y)
        steering, command_speed, free = self._pursue(x, y, yaw)
        if free < c.avoid_backoff:
            self._backing = True
        elif free >= c.avoid_resume:
            self._backing = False
        if self._backing:
            # Reversing with the wheels the other way turns the heading the same way as the
            # freest arc forward would, away from the obstacle ahead.
            self.stats.backoff_steps += 1
            steering, command_speed = -steering, -c.backoff_speed
        if abs(command_speed) > c.stuck_min_command and abs(speed) < c.stuck_max_speed:
            if self._slow_since is None:
                self._slow_since = t
            elif _elapsed(t, self._slow_since, c.stuck_time):
                self.stats.stuck_events += 1
                self._state = DriverState.RECOVER_FORWARD
                self._recover_since = t
                self._moving_since = None
                return self._recover(t, x, y, yaw, speed)
        else:
            self._slow_since = None
        command = DriveCommand(DriveMode.SPEED, speed=command_speed, steering_angle=steering, direction=1)
        return DriverOutput(command, self._state, self._goal)

    def _recover(self, t: float, x: float, y: float, yaw: float, speed: float) -> DriverOutput:
        c = self.config
        if _elapsed(t, self._recover_since, c.recovery_timeout):
            self.stats.giveups += 1
            self._consecutive_giveups += 1
            if self._consecutive_giveups >= c.resets_after_giveups:
                self._state = DriverState.RESET
                return DriverOutput(
                    DriveCommand(DriveMode.SPEED),
                    self._state,
                    self._goal,
                    want_reset=True,
                )
            self._new_goal(t, x, y)
            self._enter_drive()
            return self._drive(t, x, y, yaw, speed)
        accelerator, direction = self._sawtooth(t - self._recover_since)
        if abs(speed) > c.free_speed:
            if self._moving_since is None:
                self._moving_since = t
                self._held = (accelerator, 1 if speed > 0 else -1)
            elif _elapsed(t, self._moving_since, c.free_time):
                self.stats.recoveries += 1
                self._consecutive_giveups = 0
                self._enter_drive()
                return self._drive(t, x, y, yaw, speed)
            # Moving again: keep the pedal and the direction that got it moving rather
            # than let the sawtooth drop the accelerator or reverse into the trap.
            accelerator, direction = self._held
        else:
            self._moving_since = None
        self._state = DriverState.RECOVER_FORWARD if direction > 0 else DriverState.RECOVER_REVERSE
        # Wheels straight: a stuck driver rocks the vehicle along its own track.
        command = DriveCommand(DriveMode.RAW, accelerator=accelerator, direction=direction)
        return DriverOutput(command, self._state, self._goal)

    def _sawtooth(self, elapsed: float) -> tuple[float, int]:
        """Accelerator and direction ``elapsed`` s into a recovery."""
        c = self.config
        phase_length = c.teeth_per_direction * c.tooth_period
        phase = math.floor((elapsed + _TIME_EPS) / phase_length)
        direction = 1 if phase % 2 == 0 else -1
        in_tooth = (elapsed - phase * phase_length + _TIME_EPS) % c.tooth_period
        ramp = min(max(in_tooth - _TIME_EPS, 0.0) / c.tooth_period, 1.0)
        return c.recovery_accelerator * ramp, direction

    def _pursue(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """Pure-pursuit steering angle (rad) and speed (m/s) towards the goal, steered off
        obstacles, and the m of its arc that are free (``_avoid``)."""
        c = self.config
        sx, sy = self._line_start
        gx, gy = self._goal
        length = math.hypot(gx - sx, gy - sy)
        if length < 1e-9:
            tx, ty = gx, gy
        else:
            ux, uy = (gx - sx) / length, (gy - sy) / length
            along = min(max((x - sx) * ux + (y - sy) * uy, 0.0), length)
            ahead = min(along + c.lookahead, length)
            tx, ty = sx + ux * ahead, sy + uy * ahead
        rx, ry = tx - x, ty - y
        cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
        local_x = cos_yaw * rx + sin_yaw * ry
        local_y = -sin_yaw * rx + cos_yaw * ry
        alpha = math.atan2(local_y, local_x)
        if abs(alpha) >= math.pi / 2:
            # Behind the vehicle pure pursuit's sin(alpha) shrinks again: turn at full lock.
            steering = math.copysign(c.max_steering_angle, alpha)
        else:
            distance = max(math.hypot(local_x, local_y), 1e-6)
            steering = math.atan2(2.0 * c.wheelbase * math.sin(alpha), distance)
        steering = min(max(steering, -c.max_steering_angle), c.max_steering_angle)
        steering, free = self._avoid(x, y, yaw, steering)
        turn = abs(steering) / c.max_steering_angle
        speed = c.cruise_speed * (1.0 - (1.0 - c.turn_speed_fraction) * turn)
        return steering, min(speed, c.max_speed), free

    def _new_goal(self, t: float, x: float, y: float) -> None:
        """Draw a goal inside the world minus the margin, goal_min..max_distance away.

        When no draw falls within the distances (a small world, a vehicle near a
        corner) the draw closest to them is taken.
        """
        c = self.config
        half_x = c.world_size_x / 2 - c.goal_margin
        half_y = c.world_size_y / 2 - c.goal_margin
        best, best_miss = (0.0, 0.0), math.inf
        for _ in range(c.goal_attempts):
            gx = float(self._rng.uniform(-half_x, half_x))
            gy = float(self._rng.uniform(-half_y, half_y))
            if self._obstacles is not None and self._obstacles.blocked_at(np.array([gx]), np.array([gy]))[0]:
                continue
            distance = math.hypot(gx - x, gy - y)
            miss = max(c.goal_min_distance - distance, distance - c.goal_max_distance, 0.0)
            if miss < best_miss:
                best, best_miss = (gx, gy), miss
            if miss == 0.0:
                break
        self._goal = best
        self._line_start = (x, y)
        self._goal_since = t

    def _enter_drive(self) -> None:
        self._state = DriverState.DRIVE
        self._slow_since = None
        self._moving_since = None
        self._backing = False


def _arc(steering: float, wheelbase: float, horizon: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every 0.25 m along the bicycle-model arc of ``steering``, vehicle frame."""
    s = np.arange(0.25, horizon + 1e-9, 0.25)
    curvature = math.tan(steering) / wheelbase
    if abs(curvature) < 1e-9:
        return s, np.zeros_like(s)
    return np.sin(curvature * s) / curvature, (1.0 - np.cos(curvature * s)) / curvature


def _elapsed(t: float, since: float, duration: float) -> bool:
    """Whether at least ``duration`` s have passed from ``since`` to ``t``."""
    return t - since >= duration - _TIME_EPS
