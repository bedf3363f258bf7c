#!/usr/bin/env python3
"""Drives the simulated vehicle between random goals for data collection.

Subscribes ground_truth/odom and, to steer around trees and rocks the way the paper's
human driver does, the obstacle cells (100) of the latched ground_truth/terrain (never
its classes: the driver does not know the mobility it drives on); publishes cmd_drive
at ~rate Hz of sim time, driver/goal and diagnostics; calls sim/reset_vehicle (random pose) when the driver gives up too
often. The behaviour is ssma_sim.driver.RandomGoalDriver; its parameters come from the
private namespace (config/driver.yaml), the world and vehicle limits from the sim's.

Commands are computed on the odometry, not on a timer: each control tick t (k / rate s
of sim time) is served by the odometry sample that is the newest state at t
(ssma_sim.driver.ControlTicks) and stamped t. With a simulator in lockstep (its
``/sim/lockstep`` is then the control period) the sim waits at t for that command, and the
drive is the same on any load. Once subscribed (and holding the obstacle grid), the node
sends one ready message, a hold command stamped 0, that starts a simulator in lockstep.

Faults, counted by name on diagnostics: odometry with a NaN/inf pose or twist
(``dropped_nan_odometry``) is not given to the driver, but the ticks it serves still get
their command, a hold (speed 0, wheels straight), so that a simulator in lockstep is not
left waiting; odometry stamped before the previous sample (``time_jumped_back``: a looped
bag, a restarted simulator) starts the driver over; a terrain grid that does not hold its
width x height cells or is rotated is ignored (``dropped_bad_terrain_grid``); without a grid
the driver drives without obstacle avoidance (``obstacle_grid`` "missing", else the number
of obstacle cells, "off" without ~avoid_obstacles) and takes one that comes later.
"""

import collections
import dataclasses
import math
import sys
import threading
import time

import numpy as np
import rospy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import OccupancyGrid, Odometry

from ssma_msgs.msg import DriveCommand as DriveCommandMsg
from ssma_msgs.srv import ResetVehicle
from ssma_sim.driver import (
    SIM_PARAMS,
    ControlTicks,
    DriveCommand,
    DriveMode,
    DriverConfig,
    DriverNodeConfig,
    DriverState,
    ObstacleGrid,
    RandomGoalDriver,
    TimeMovedBackwards,
    node_configs,
)
from ssma_sim.params import ConfigError


def read_configs() -> tuple[DriverNodeConfig, DriverConfig]:
    """Both configs from rosparam; a ConfigError names the offending parameter."""
    sim = {name: rospy.get_param(name) for name in SIM_PARAMS.values() if rospy.has_param(name)}
    return node_configs(rospy.get_param("~", {}), sim)


class DriverNode:
    """Feeds ground truth to the driver and its commands to the vehicle."""

    def __init__(self, config: DriverNodeConfig, driver_config: DriverConfig, ticks: ControlTicks):
        self._config = config
        self._driver_config = driver_config
        self._driver = RandomGoalDriver(driver_config)
        self._ticks = ticks
        self._ready = threading.Event()
        self._last_goal = None
        self._last_goal_stamp = -math.inf
        self._last_diagnostics = -math.inf
        self._cmd_pub = rospy.Publisher("cmd_drive", DriveCommandMsg, queue_size=100)
        self._goal_pub = rospy.Publisher("driver/goal", PointStamped, queue_size=10, latch=True)
        self._diag_pub = rospy.Publisher("diagnostics", DiagnosticArray, queue_size=10)
        self._reset = rospy.ServiceProxy("sim/reset_vehicle", ResetVehicle)
        self._obstacles = None
        self._obstacle_cells = None  # of the grid in use; None: no grid yet
        self._faults = collections.Counter()
        self._state = DriverState.DRIVE  # of the driver's last step
        self._have_grid = threading.Event()
        # Every sample: each control tick needs the one that was the newest state at it.
        self._odom_sub = rospy.Subscriber(
            "ground_truth/odom", Odometry, self._on_odom, queue_size=1000, tcp_nodelay=True
        )
        if config.avoid_obstacles:
            rospy.Subscriber("ground_truth/terrain", OccupancyGrid, self._on_terrain, queue_size=1)

    def _on_terrain(self, msg: OccupancyGrid) -> None:
        info = msg.info
        data = np.asarray(msg.data, dtype=np.int16)
        if info.width == 0 or info.height == 0 or data.size != info.width * info.height:
            self._faults["dropped_bad_terrain_grid"] += 1
            rospy.logerr(
                "driver: ground_truth/terrain: %d cells for %dx%d: ignored", data.size, info.width, info.height
            )
            return
        q = info.origin.orientation
        if abs(q.z) > 1e-6 or abs(q.x) > 1e-6 or abs(q.y) > 1e-6:
            self._faults["dropped_bad_terrain_grid"] += 1
            rospy.logerr("driver: ground_truth/terrain: rotated grids are not supported: ignored")
            return
        self._obstacles = ObstacleGrid(
            data.reshape(info.height, info.width) == 100,
            (info.origin.position.x, info.origin.position.y),
            info.resolution,
            self._driver_config.avoid_clearance,
        )
        if self._ready.is_set():
            rospy.logwarn("driver: a new obstacle grid while driving (this run will not repeat exactly)")
        self._driver.set_obstacles(self._obstacles)
        self._obstacle_cells = int((data == 100).sum())
        self._have_grid.set()
        rospy.loginfo("driver: steering around %d obstacle cells", self._obstacle_cells)

    def start(self, connect_timeout: float) -> None:
        """Waits (wall time) for the obstacle grid and the simulator's connections, then
        sends the ready message. Ticks are served from then on."""
        if self._config.avoid_obstacles and not self._have_grid.wait(self._config.obstacles_timeout):
            rospy.logwarn("driver: no ground_truth/terrain: driving without obstacle avoidance")
        deadline = time.monotonic() + connect_timeout
        while not rospy.is_shutdown() and time.monotonic() < deadline:
            if self._cmd_pub.get_num_connections() > 0 and self._odom_sub.get_num_connections() > 0:
                break
            time.sleep(0.01)
        else:
            if not rospy.is_shutdown():
                rospy.logwarn("driver: no simulator connected after %.0f s: sending ready anyway", connect_timeout)
        self._ready.set()
        self._cmd_pub.publish(self._command(DriveCommand(mode=DriveMode.SPEED), rospy.Time()))

    def _on_odom(self, msg: Odometry) -> None:
        if not self._ready.is_set():
            return
        p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
        finite = all(math.isfinite(x) for x in (p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.x))
        if not finite:
            self._faults["dropped_nan_odometry"] += 1
            rospy.logwarn_throttle(5.0, "driver: odometry with NaN/inf pose or twist: holding the vehicle")
        try:
            ticks = self._ticks.due(msg.header.stamp.to_sec())
        except TimeMovedBackwards as error:
            self._faults["time_jumped_back"] += 1
            self._start_over(str(error))
            ticks = self._ticks.due(msg.header.stamp.to_sec())
        for tick in ticks:
            self._tick(rospy.Time.from_sec(tick), msg if finite else None)

    def _start_over(self, why: str) -> None:
        rospy.logwarn("driver: sim time jumped back (%s): the driver starts over", why)
        self._driver = RandomGoalDriver(self._driver_config)
        self._driver.set_obstacles(self._obstacles)
        self._ticks = ControlTicks(self._ticks.period, self._ticks.odom_period)
        self._last_goal_stamp = self._last_diagnostics = -math.inf

    @staticmethod
    def _command(c: DriveCommand, stamp: rospy.Time) -> DriveCommandMsg:
        msg = DriveCommandMsg(
            mode=int(c.mode),
            speed=c.speed,
            steering_angle=c.steering_angle,
            accelerator=c.accelerator,
            direction=c.direction,
            brake=c.brake,
        )
        msg.header.stamp = stamp
        msg.header.frame_id = "base_link"
        return msg

    def _tick(self, now: rospy.Time, odom: Odometry | None) -> None:
        """The command of tick ``now`` from ``odom``; a hold without (its odometry was not finite)."""
        if odom is None:
            self._cmd_pub.publish(self._command(DriveCommand(mode=DriveMode.SPEED), now))
            goal = None
        else:
            p, q = odom.pose.pose.position, odom.pose.pose.orientation
            yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
            out = self._driver.step(now.to_sec(), p.x, p.y, yaw, odom.twist.twist.linear.x)
            if out.want_reset:
                self._reset_vehicle(now)
            self._cmd_pub.publish(self._command(out.command, now))
            goal, self._state = out.goal, out.state
        # Re-sent each second so that a late rviz or rosbag still sees the goal.
        if goal is not None and (goal != self._last_goal or now.to_sec() - self._last_goal_stamp >= 1.0):
            msg = PointStamped()
            msg.header.stamp = now
            msg.header.frame_id = "map"
            msg.point.x, msg.point.y = goal
            self._goal_pub.publish(msg)
            self._last_goal, self._last_goal_stamp = goal, now.to_sec()
        if now.to_sec() - self._last_diagnostics >= 1.0:
            self._publish_diagnostics(now, self._state, holding=odom is None)
            self._last_diagnostics = now.to_sec()

    def _reset_vehicle(self, now: rospy.Time) -> None:
        # Stamped with the tick: a simulator in lockstep resets the vehicle when this tick's
        # command acts (a period on), just before it, and answers then.
        rospy.logwarn(
            "driver: gave up %d times in a row: resetting the vehicle",
            self._driver_config.resets_after_giveups,
        )
        try:
            self._reset.wait_for_service(timeout=self._config.reset_timeout)
            response = self._reset(random=True, x=0.0, y=0.0, yaw=0.0, stamp=now)
            success, message = response.success, response.message
        except (rospy.ROSException, rospy.ServiceException) as error:
            success, message = False, str(error)
        if success:
            rospy.loginfo("driver: vehicle reset to (%.1f, %.1f)", response.x, response.y)
        else:
            rospy.logerr("driver: sim/reset_vehicle failed: %s", message)
        self._driver.on_reset(now.to_sec(), success)

    def _publish_diagnostics(self, now: rospy.Time, state: DriverState, holding: bool) -> None:
        stats = dataclasses.asdict(self._driver.stats)
        message = "HOLD: odometry not finite" if holding else state.value
        status = DiagnosticStatus(name="driver", hardware_id="ssma_sim", message=message)
        grid = "off" if not self._config.avoid_obstacles else "missing"
        grid = grid if self._obstacle_cells is None else str(self._obstacle_cells)
        ok = state is DriverState.DRIVE and not holding and grid != "missing"
        status.level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
        status.values = [KeyValue(key="state", value=state.value)]
        status.values += [KeyValue(key=k, value=str(v)) for k, v in stats.items()]
        status.values.append(KeyValue(key="obstacle_grid", value=grid))
        for key in ("dropped_nan_odometry", "time_jumped_back", "dropped_bad_terrain_grid"):
            status.values.append(KeyValue(key=key, value=str(self._faults[key])))
        array = DiagnosticArray(status=[status])
        array.header.stamp = now
        self._diag_pub.publish(array)


def control_ticks(config: DriverNodeConfig) -> ControlTicks:
    """The control period: the simulator's lockstep period when it has one (the two must
    agree, or the sim would wait for ticks the driver does not serve), else 1 / ~rate."""
    lockstep = float(rospy.get_param("/sim/lockstep", 0.0) or 0.0)
    period = 1.0 / config.rate
    if lockstep > 0:
        if abs(lockstep - period) > 1e-9:
            rospy.loginfo("driver: the simulator's lockstep sets the control period: %.3f s (~rate %.1f Hz)", lockstep, config.rate)
        period = lockstep
    odom_rate = float(rospy.get_param("/sim/sensors/odom_rate", ODOM_RATE))
    return ControlTicks(period, 1.0 / odom_rate)


#: Hz of the simulator's ground_truth/odom when its parameter is not set (config/sensors.yaml)
ODOM_RATE = 50.0
#: s of wall time the driver waits for the simulator's connections before its ready message
CONNECT_TIMEOUT = 60.0


def main() -> int:
    rospy.init_node("driver")
    # The simulator's parameters first (roslaunch sets them before it starts the nodes).
    deadline = time.monotonic() + 5.0
    while not rospy.is_shutdown() and not all(rospy.has_param(name) for name in SIM_PARAMS.values()):
        if time.monotonic() > deadline:
            break  # read_configs names the missing one
        time.sleep(0.05)
    if rospy.is_shutdown():
        return 0
    try:
        config, driver_config = read_configs()
        ticks = control_ticks(config)
    except (ConfigError, ValueError) as error:
        key, reason = (error.key, error.reason) if isinstance(error, ConfigError) else ("/sim/sensors/odom_rate", str(error))
        rospy.logfatal("driver: parameter %s: %s", key, reason)
        return 1
    node = DriverNode(config, driver_config, ticks)
    node.start(CONNECT_TIMEOUT)
    rospy.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
