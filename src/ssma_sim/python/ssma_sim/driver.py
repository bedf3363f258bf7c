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

This module holds the decision logic; the configs (:mod:`ssma_sim.driver_config`), the
control ticks (:mod:`ssma_sim.driver_ticks`) and the obstacle grid
(:mod:`ssma_sim.obstacle_grid`) live in modules of their own and are re-exported here, so
that ``from ssma_sim.driver import ...`` gives all of them.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from ssma_sim.driver_config import SIM_PARAMS, DriverConfig, DriverNodeConfig, node_configs
from ssma_sim.driver_ticks import ControlTicks, TimeMovedBackwards
from ssma_sim.obstacle_grid import ObstacleGrid

__all__ = [
    "SIM_PARAMS",
    "ControlTicks",
    "DriveCommand",
    "DriveMode",
    "DriverConfig",
    "DriverNodeConfig",
    "DriverOutput",
    "DriverState",
    "DriverStats",
    "ObstacleGrid",
    "RandomGoalDriver",
    "TimeMovedBackwards",
    "node_configs",
]

# Timers compare sums of float time steps; without a little slack a 25 s timeout
# sampled at 20 Hz fires one step late.
_TIME_EPS = 1e-9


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
