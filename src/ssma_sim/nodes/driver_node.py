#!/usr/bin/env python3
"""Drives the simulated vehicle between random goals for data collection.

Subscribes ground_truth/odom and, to steer around trees and rocks the way the paper's
human driver does, the obstacle cells (100) of the latched ground_truth/terrain (never
its classes: the driver does not know the mobility it drives on); publishes cmd_drive
at ~rate Hz of sim time, driver/goal and diagnostics; calls sim/reset_vehicle (random pose) when the driver gives up too
often. The behaviour is ssma_sim.driver.RandomGoalDriver; its parameters come from the
private namespace (config/driver.yaml), the world and vehicle limits from the sim's.
"""

import dataclasses
import math
import sys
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
    DriveMode,
    DriverConfig,
    DriverNodeConfig,
    DriverState,
    ObstacleGrid,
    RandomGoalDriver,
    node_configs,
)
from ssma_sim.params import ConfigError


def read_configs() -> tuple[DriverNodeConfig, DriverConfig]:
    """Both configs from rosparam; a ConfigError names the offending parameter."""
    sim = {name: rospy.get_param(name) for name in SIM_PARAMS.values() if rospy.has_param(name)}
    return node_configs(rospy.get_param("~", {}), sim)


class DriverNode:
    """Feeds ground truth to the driver and its commands to the vehicle."""

    def __init__(self, config: DriverNodeConfig, driver_config: DriverConfig):
        self._config = config
        self._driver_config = driver_config
        self._driver = RandomGoalDriver(driver_config)
        self._odom = None
        self._last_goal = None
        self._last_goal_stamp = -math.inf
        self._last_diagnostics = -math.inf
        self._last_tick = -math.inf
        self._cmd_pub = rospy.Publisher("cmd_drive", DriveCommandMsg, queue_size=1)
        self._goal_pub = rospy.Publisher("driver/goal", PointStamped, queue_size=1, latch=True)
        self._diag_pub = rospy.Publisher("diagnostics", DiagnosticArray, queue_size=1)
        self._reset = rospy.ServiceProxy("sim/reset_vehicle", ResetVehicle)
        self._obstacles = None
        self._grid_wait_since = None
        rospy.Subscriber("ground_truth/odom", Odometry, self._on_odom, queue_size=1)
        if config.avoid_obstacles:
            rospy.Subscriber("ground_truth/terrain", OccupancyGrid, self._on_terrain, queue_size=1)

    def _on_terrain(self, msg: OccupancyGrid) -> None:
        info = msg.info
        data = np.asarray(msg.data, dtype=np.int16)
        if info.width == 0 or info.height == 0 or data.size != info.width * info.height:
            rospy.logerr(
                "driver: ground_truth/terrain: %d cells for %dx%d: ignored", data.size, info.width, info.height
            )
            return
        q = info.origin.orientation
        if abs(q.z) > 1e-6 or abs(q.x) > 1e-6 or abs(q.y) > 1e-6:
            rospy.logerr("driver: ground_truth/terrain: rotated grids are not supported: ignored")
            return
        self._obstacles = ObstacleGrid(
            data.reshape(info.height, info.width) == 100,
            (info.origin.position.x, info.origin.position.y),
            info.resolution,
            self._driver_config.avoid_clearance,
        )
        self._driver.set_obstacles(self._obstacles)
        rospy.loginfo("driver: steering around %d obstacle cells", int((data == 100).sum()))

    def _on_odom(self, msg: Odometry) -> None:
        self._odom = msg

    def spin(self) -> None:
        rate = rospy.Rate(self._config.rate)
        while not rospy.is_shutdown():
            self._tick()
            try:
                rate.sleep()
            except rospy.ROSTimeMovedBackwardsException:
                pass  # _tick starts the driver over
            except rospy.ROSInterruptException:
                break

    def _start_over(self) -> None:
        rospy.logwarn("driver: sim time jumped back: the driver starts over")
        self._driver = RandomGoalDriver(self._driver_config)
        self._driver.set_obstacles(self._obstacles)
        self._last_goal_stamp = self._last_diagnostics = -math.inf

    def _tick(self) -> None:
        odom = self._odom
        if odom is None:
            if rospy.get_time() > 5.0:  # the simulator's first odometry takes a moment
                rospy.logwarn_throttle(5.0, "driver: no ground_truth/odom yet")
            return
        now = rospy.Time.now()
        if self._config.avoid_obstacles and self._obstacles is None:
            # Drive only once the obstacles are known; hold the vehicle (stamped, so a
            # simulator in lockstep waits) for up to obstacles_timeout s of wall time.
            if self._grid_wait_since is None:
                self._grid_wait_since = time.monotonic()
            if time.monotonic() - self._grid_wait_since < self._config.obstacles_timeout:
                hold = DriveCommandMsg(mode=int(DriveMode.SPEED), speed=0.0)
                hold.header.stamp = now
                hold.header.frame_id = "base_link"
                self._cmd_pub.publish(hold)
                return
            rospy.logwarn_once("driver: no ground_truth/terrain: driving without obstacle avoidance")
        if now.to_sec() < self._last_tick:
            self._start_over()
        self._last_tick = now.to_sec()
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        out = self._driver.step(now.to_sec(), p.x, p.y, yaw, odom.twist.twist.linear.x)
        if out.want_reset:
            self._reset_vehicle()
        c = out.command
        msg = DriveCommandMsg(
            mode=int(c.mode),
            speed=c.speed,
            steering_angle=c.steering_angle,
            accelerator=c.accelerator,
            direction=c.direction,
            brake=c.brake,
        )
        msg.header.stamp = now
        msg.header.frame_id = "base_link"
        self._cmd_pub.publish(msg)
        # Re-sent each second so that a late rviz or rosbag still sees the goal.
        if out.goal is not None and (out.goal != self._last_goal or now.to_sec() - self._last_goal_stamp >= 1.0):
            goal = PointStamped()
            goal.header.stamp = now
            goal.header.frame_id = "map"
            goal.point.x, goal.point.y = out.goal
            self._goal_pub.publish(goal)
            self._last_goal, self._last_goal_stamp = out.goal, now.to_sec()
        if now.to_sec() - self._last_diagnostics >= 1.0:
            self._publish_diagnostics(now, out.state)
            self._last_diagnostics = now.to_sec()

    def _reset_vehicle(self) -> None:
        rospy.logwarn(
            "driver: gave up %d times in a row: resetting the vehicle",
            self._driver_config.resets_after_giveups,
        )
        try:
            self._reset.wait_for_service(timeout=self._config.reset_timeout)
            response = self._reset(random=True, x=0.0, y=0.0, yaw=0.0)
            success, message = response.success, response.message
        except (rospy.ROSException, rospy.ServiceException) as error:
            success, message = False, str(error)
        if success:
            rospy.loginfo("driver: vehicle reset to (%.1f, %.1f)", response.x, response.y)
        else:
            rospy.logerr("driver: sim/reset_vehicle failed: %s", message)
        self._driver.on_reset(rospy.get_time(), success)

    def _publish_diagnostics(self, now: rospy.Time, state: DriverState) -> None:
        stats = dataclasses.asdict(self._driver.stats)
        status = DiagnosticStatus(name="driver", hardware_id="ssma_sim", message=state.value)
        status.level = DiagnosticStatus.OK if state is DriverState.DRIVE else DiagnosticStatus.WARN
        status.values = [KeyValue(key="state", value=state.value)]
        status.values += [KeyValue(key=k, value=str(v)) for k, v in stats.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = now
        self._diag_pub.publish(array)


def main() -> int:
    rospy.init_node("driver")
    # The simulator's parameters first (roslaunch sets them before it starts the nodes),
    # then cmd_drive is advertised, then sim time: a simulator in lockstep waits for this
    # publisher before it starts its clock.
    while not rospy.is_shutdown() and not all(rospy.has_param(name) for name in SIM_PARAMS.values()):
        if rospy.Time.now().to_sec() > 5.0:
            break  # a running simulator without them: read_configs names the missing one
        time.sleep(0.05)
    if rospy.is_shutdown():
        return 0
    try:
        config, driver_config = read_configs()
    except ConfigError as error:
        rospy.logfatal("driver: parameter %s: %s", error.key, error.reason)
        return 1
    node = DriverNode(config, driver_config)
    while not rospy.is_shutdown() and rospy.Time.now().is_zero():
        time.sleep(0.05)  # wall time: sim time does not run before /clock does
    if rospy.is_shutdown():
        return 0
    node.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
