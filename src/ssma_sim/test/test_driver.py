"""Tests of the random-goal driver core against a small kinematic vehicle model.

Its configs (parameters, errors naming the bad key) and the control ticks of driver_node:
test_driver_params.py.
"""

import dataclasses
import math
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "python"))

from ssma_sim.driver import (
    DriveMode,
    DriverConfig,
    DriverState,
    ObstacleGrid,
    RandomGoalDriver,
)

DT = 0.05  # s, the node's 20 Hz


@dataclasses.dataclass
class KinematicVehicle:
    """Bicycle model: SPEED mode tracks the speed with a limited acceleration, RAW
    mode accelerates with the accelerator. ``glued`` holds it in place (a stuck
    vehicle); ``treadmill`` reports speed but never moves (a goal it cannot reach)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    speed: float = 0.0
    wheelbase: float = 0.9
    max_accel: float = 2.0  # m/s^2 at full accelerator and for the speed controller
    drag: float = 0.3  # 1/s, speed lost per second in RAW mode
    glued: bool = False
    treadmill: bool = False

    def apply(self, command, dt):
        if self.glued:
            self.speed = 0.0
            return
        if command.mode == DriveMode.SPEED:
            error = command.speed - self.speed
            self.speed += max(-self.max_accel * dt, min(self.max_accel * dt, error))
        else:
            accel = command.direction * command.accelerator * self.max_accel
            self.speed += (accel - self.drag * self.speed) * dt
        if self.treadmill:
            return
        self.yaw += self.speed * math.tan(command.steering_angle) / self.wheelbase * dt
        self.x += self.speed * math.cos(self.yaw) * dt
        self.y += self.speed * math.sin(self.yaw) * dt


def run(driver, vehicle, duration, on_step=None, start_step=0):
    """Steps driver and vehicle at DT for duration s; returns one record per step."""
    records = []
    for k in range(start_step, start_step + round(duration / DT)):
        t = k * DT
        if on_step is not None:
            on_step(t, vehicle)
        out = driver.step(t, vehicle.x, vehicle.y, vehicle.yaw, vehicle.speed)
        records.append((t, out, vehicle.speed))
        if out.want_reset:
            break
        vehicle.apply(out.command, DT)
    return records


def first_time(records, predicate):
    return next(t for t, out, _ in records if predicate(out))


def test_drives_to_goals_in_open_space():
    config = DriverConfig(seed=3)
    driver = RandomGoalDriver(config)
    vehicle = KinematicVehicle()
    goals = []
    starts = []

    def note_goal(t, v):
        if driver.goal is not None and (not goals or goals[-1] != driver.goal):
            goals.append(driver.goal)
            starts.append((v.x, v.y))

    records = run(driver, vehicle, 600.0, on_step=note_goal)
    # ~30 m a goal at up to 1.5 m/s: a goal every ~25 s.
    assert driver.stats.goals_reached >= 15
    assert driver.stats.goals_timed_out == 0
    assert driver.stats.stuck_events == 0
    assert all(out.state is DriverState.DRIVE for _, out, _ in records)
    half = 50.0 - config.goal_margin
    for (gx, gy), (sx, sy) in zip(goals, starts, strict=True):
        assert abs(gx) <= half and abs(gy) <= half
        # The goal was drawn from the pose of the step before it appeared.
        assert 15.0 - 0.2 <= math.hypot(gx - sx, gy - sy) <= 45.0 + 0.2
    steering = [out.command.steering_angle for _, out, _ in records]
    speeds = [out.command.speed for _, out, _ in records]
    assert max(abs(s) for s in steering) <= config.max_steering_angle + 1e-12
    assert min(speeds) >= 0.75 - 1e-9 and max(speeds) <= 1.5 + 1e-9
    # Full lock slows to turn_speed_fraction of cruise; straight runs go at cruise.
    full_lock = [
        out.command.speed for _, out, _ in records if abs(out.command.steering_angle) == config.max_steering_angle
    ]
    assert full_lock and all(s == pytest.approx(0.75) for s in full_lock)


def _forest(seed=5, trees=60, resolution=0.25):
    """A 100 m world's obstacle cells: square trees of 0.5-1 m, none near the origin."""
    rng = np.random.default_rng(seed)
    blocked = np.zeros((400, 400), dtype=bool)
    centres = []
    while len(centres) < trees:
        cx, cy = rng.uniform(-40.0, 40.0, size=2)
        if math.hypot(cx, cy) < 5.0:
            continue
        half = rng.uniform(0.25, 0.5)
        ix0, ix1 = (int((c + 50.0) / resolution) for c in (cx - half, cx + half))
        iy0, iy1 = (int((c + 50.0) / resolution) for c in (cy - half, cy + half))
        blocked[iy0 : iy1 + 1, ix0 : ix1 + 1] = True
        centres.append((cx, cy))
    return blocked


def _closest_approach(blocked, track, resolution=0.25):
    """Smallest distance (m) from a track's points to the centre of a blocked cell."""
    iy, ix = np.nonzero(blocked)
    cells = np.stack([(ix + 0.5) * resolution - 50.0, (iy + 0.5) * resolution - 50.0], axis=1)
    track = np.asarray(track)
    return min(float(np.min(np.hypot(*(cells - p).T))) for p in track)


def test_obstacle_grid_grows_cells_by_the_clearance():
    blocked = np.zeros((20, 20), dtype=bool)
    blocked[10, 10] = True  # the cell spanning x, y in [0, 0.25) with the origin at -2.5
    grid = ObstacleGrid(blocked, (-2.5, -2.5), 0.25, clearance=0.6)
    x = np.array([0.1, 0.1 + 0.5, 0.1 + 0.75, 0.1, -2.4, 10.0])
    y = np.array([0.1, 0.1, 0.1, 0.1 - 0.5, -2.4, 10.0])
    # The cell, 2 cells away (0.5 m <= 0.6), 3 cells away (0.75 m), 2 below, a far
    # corner, outside the grid.
    assert grid.blocked_at(x, y).tolist() == [True, True, False, True, False, False]
    with pytest.raises(ValueError, match="2-D"):
        ObstacleGrid(np.zeros(5, dtype=bool), (0.0, 0.0), 0.25, 0.6)


def test_steers_around_obstacles_and_draws_goals_off_them():
    blocked = _forest()
    config = DriverConfig(seed=4)
    tracks = {}
    for avoid in (False, True):
        driver = RandomGoalDriver(config)
        grid = ObstacleGrid(blocked, (-50.0, -50.0), 0.25, config.avoid_clearance)
        if avoid:
            driver.set_obstacles(grid)
        vehicle = KinematicVehicle()
        track, goals = [], set()

        def note(t, v, driver=driver, track=track, goals=goals):
            track.append((v.x, v.y))
            if driver.goal is not None:
                goals.add(driver.goal)

        run(driver, vehicle, 600.0, on_step=note)
        tracks[avoid] = (track, driver, goals, grid)
    track, driver, goals, grid = tracks[True]
    # Half the vehicle's width (0.385 m) and a little: it never touches a tree.
    assert _closest_approach(blocked, track) > 0.5
    assert driver.stats.goals_reached >= 10
    assert not any(grid.blocked_at(np.array([gx]), np.array([gy]))[0] for gx, gy in goals)
    # The same drive without the grid runs through trees: the check above can fail.
    assert _closest_approach(blocked, tracks[False][0]) < 0.2


def test_pure_pursuit_steers_towards_the_goal():
    driver = RandomGoalDriver(DriverConfig(seed=1))
    out = driver.step(0.0, 0.0, 0.0, 0.0, 0.0)
    gx, gy = out.goal
    bearing = math.atan2(gy, gx)
    # Facing the goal: straight ahead at cruise speed.
    driver = RandomGoalDriver(DriverConfig(seed=1))
    out = driver.step(0.0, 0.0, 0.0, bearing, 0.0)
    assert out.command.steering_angle == pytest.approx(0.0, abs=1e-9)
    assert out.command.speed == pytest.approx(1.5)
    # Goal 0.2 rad to the left: pure pursuit 2 L sin(a) / Ld with Ld = lookahead.
    driver = RandomGoalDriver(DriverConfig(seed=1))
    out = driver.step(0.0, 0.0, 0.0, bearing - 0.2, 0.0)
    expected = math.atan2(2 * 0.9 * math.sin(0.2), 3.0)
    assert out.command.steering_angle == pytest.approx(expected, rel=1e-9)
    assert out.command.speed == pytest.approx(1.5 * (1 - 0.5 * expected / 0.5))
    # Goal behind, slightly to the right: full lock to the right, half speed.
    driver = RandomGoalDriver(DriverConfig(seed=1))
    out = driver.step(0.0, 0.0, 0.0, bearing + math.pi - 0.1, 0.0)
    assert out.command.steering_angle == pytest.approx(-0.5)
    assert out.command.speed == pytest.approx(0.75)


def test_glued_vehicle_sawtooth_then_giveup_then_reset():
    # resets_after_giveups 2 (the default is 1: see the next test) to see both ends of a give-up.
    driver = RandomGoalDriver(DriverConfig(seed=2, resets_after_giveups=2))
    records = run(driver, KinematicVehicle(glued=True), 120.0)
    by_time = {round(t / DT): (out, speed) for t, out, speed in records}

    def at(t):
        return by_time[round(t / DT)][0]

    # Stuck after 1.5 s of a commanded speed > 0.3 m/s at |speed| < 0.1 m/s.
    assert at(1.45).state is DriverState.DRIVE
    assert at(1.45).command.mode == DriveMode.SPEED
    assert at(1.5).state is DriverState.RECOVER_FORWARD
    assert at(1.5).command.mode == DriveMode.RAW
    first_goal = at(1.5).goal
    # Sawtooth: 0 -> 1 over each 1 s tooth, three teeth forward, then three reverse.
    for k, expected in [(0.0, 0.0), (0.5, 0.5), (0.95, 0.95), (1.0, 0.0), (1.25, 0.25)]:
        assert at(1.5 + k).command.accelerator == pytest.approx(expected, abs=1e-6)
        assert at(1.5 + k).command.direction == 1
    teeth = [round(t, 2) for t, out, _ in records if 1.5 <= t < 13.5]
    assert len(teeth) == 240
    drops = [
        round(t, 2)
        for (t, out, _), (_, prev, _) in zip(records[1:], records[:-1], strict=True)
        if out.command.accelerator < prev.command.accelerator - 0.5
    ]
    assert drops[:8] == [2.5, 3.5, 4.5, 5.5, 6.5, 7.5, 8.5, 9.5]
    assert at(4.45).command.direction == 1
    assert at(4.5).state is DriverState.RECOVER_REVERSE
    assert at(4.5).command.direction == -1
    assert at(5.0).command.accelerator == pytest.approx(0.5, abs=1e-6)
    assert at(7.45).command.direction == -1
    assert at(7.5).command.direction == 1
    assert at(10.5).command.direction == -1
    # After recovery_timeout (12 s) it gives up: a new goal, driving again.
    assert at(13.45).state in (DriverState.RECOVER_FORWARD, DriverState.RECOVER_REVERSE)
    assert at(13.5).state is DriverState.DRIVE
    assert at(13.5).goal != first_goal
    assert driver.stats.giveups == 2
    # Still glued: stuck again 1.5 s later, second give-up 12 s after that -> reset.
    assert at(14.95).state is DriverState.DRIVE
    assert at(15.0).state is DriverState.RECOVER_FORWARD
    assert first_time(records, lambda o: o.want_reset) == pytest.approx(27.0)
    assert not any(out.want_reset for t, out, _ in records if t < 26.99)
    assert records[-1][1].state is DriverState.RESET
    assert records[-1][1].command.mode == DriveMode.SPEED
    assert records[-1][1].command.speed == 0.0
    assert driver.stats.stuck_events == 2
    assert driver.stats.recoveries == 0
    # It keeps asking until told the reset is done.
    assert driver.step(53.05, 0.0, 0.0, 0.0, 0.0).want_reset


def test_reset_then_new_goal_from_new_pose():
    driver = RandomGoalDriver(DriverConfig(seed=2))
    records = run(driver, KinematicVehicle(glued=True), 120.0)
    t_reset = records[-1][0]
    driver.on_reset(t_reset, success=True)
    assert driver.state is DriverState.DRIVE and driver.goal is None
    vehicle = KinematicVehicle(x=30.0, y=-20.0, yaw=1.0)
    out = driver.step(t_reset + DT, vehicle.x, vehicle.y, vehicle.yaw, 0.0)
    assert out.state is DriverState.DRIVE and not out.want_reset
    assert 15.0 <= math.hypot(out.goal[0] - 30.0, out.goal[1] + 20.0) <= 45.0
    assert driver.stats.resets == 1
    # With the defaults the first give-up (1.5 s to be stuck + 12 s of recovery) asks for the reset.
    assert t_reset == pytest.approx(13.5)
    # Consecutive give-ups start from zero: one more is needed for the next reset.
    records = run(driver, KinematicVehicle(glued=True), 120.0, start_step=round(t_reset / DT) + 2)
    assert records[-1][1].want_reset
    # The step at t_reset + DT already counted towards being stuck.
    assert records[-1][0] - t_reset == pytest.approx(DT + 13.5)


def test_released_mid_recovery_returns_to_drive():
    driver = RandomGoalDriver(DriverConfig(seed=4))
    vehicle = KinematicVehicle(glued=True)

    def release(t, v):
        if t >= 10.0 - 1e-9:
            v.glued = False

    records = run(driver, vehicle, 200.0, on_step=release)
    t_drive = first_time([r for r in records if r[0] > 2.0], lambda o: o.state is DriverState.DRIVE)
    # Released in the third (forward) phase; the sawtooth gets it above 0.3 m/s, then
    # it must keep moving 1 s before the driver calls it free.
    t_moving = first_time([(t, s, s) for t, _, s in records if t > 10.0], lambda s: abs(s) > 0.3)
    assert 10.0 < t_moving < 11.0
    assert t_drive == pytest.approx(t_moving + 1.0, abs=1e-9)
    # While it moves it holds the pedal and direction that freed it.
    held = [out.command for t, out, _ in records if t_moving <= t < t_drive - 1e-9]
    assert len(held) == 20
    assert {(c.accelerator, c.direction) for c in held} == {(held[0].accelerator, 1)}
    assert held[0].accelerator > 0.5
    assert driver.stats.recoveries == 1
    assert driver.stats.giveups == 0
    assert driver.stats.goals_reached >= 3
    assert not any(out.want_reset for _, out, _ in records)


def test_goal_timeout_for_a_goal_never_reached():
    driver = RandomGoalDriver(DriverConfig(seed=5))
    records = run(driver, KinematicVehicle(treadmill=True), 200.0)
    goals = [out.goal for _, out, _ in records]
    changes = [round(records[i][0], 2) for i in range(1, len(goals)) if goals[i] != goals[i - 1]]
    assert changes == [90.0, 180.0]
    assert driver.stats.goals_timed_out == 2
    assert driver.stats.stuck_events == 0


def test_same_seed_same_goals():
    def goals(seed):
        driver = RandomGoalDriver(DriverConfig(seed=seed))
        records = run(driver, KinematicVehicle(), 200.0)
        return sorted({out.goal for _, out, _ in records})

    assert goals(7) == goals(7)
    assert goals(7) != goals(8)


def test_time_must_not_go_backwards():
    driver = RandomGoalDriver(DriverConfig())
    driver.step(1.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="backwards"):
        driver.step(0.5, 0.0, 0.0, 0.0, 0.0)


def test_goal_closest_to_the_distances_in_a_small_world():
    # A 20 m world cannot hold a goal 15 m from a corner pose: the nearest miss wins.
    driver = RandomGoalDriver(DriverConfig(world_size_x=20.0, world_size_y=20.0, goal_margin=2.0))
    out = driver.step(0.0, 0.0, 0.0, 0.0, 0.0)
    gx, gy = out.goal
    assert abs(gx) <= 8.0 and abs(gy) <= 8.0
    assert math.hypot(gx, gy) > 10.0


def test_backs_off_a_wall_ahead_instead_of_driving_into_it():
    """A wall across the way 1.1 m ahead (nearer than the 1.65 m turning radius): every arc runs
    into the clearance at once. The driver reverses, wheels turned the other way (the heading
    turns as the freest arc would), until an arc is free for avoid_resume m, then drives on
    along the wall, never touching it."""
    blocked = np.zeros((160, 160), dtype=bool)  # 40 m x 40 m from (-20, -20)
    blocked[:, 84] = True  # cells centred at x = 1.125 m, the whole width
    config = DriverConfig(seed=3, world_size_x=40.0, world_size_y=40.0, goal_margin=2.0)
    closest = {}
    for backoff in (config.avoid_backoff, 0.0):
        driver = RandomGoalDriver(dataclasses.replace(config, avoid_backoff=backoff))
        driver.set_obstacles(ObstacleGrid(blocked, (-20.0, -20.0), 0.25, config.avoid_clearance))
        vehicle = KinematicVehicle()
        first = driver.step(0.0, 0.0, 0.0, 0.0, 0.0).command
        track = []
        records = run(driver, vehicle, 20.0, on_step=lambda t, v, track=track: track.append(v.x), start_step=1)
        closest[backoff] = 1.125 - max(track)
        if backoff == config.avoid_backoff:
            assert first.speed < 0 and first.steering_angle != 0 and driver.stats.backoff_steps > 0
            assert any(out.command.speed > 0 for _, out, _ in records)  # it drives on once clear
            assert driver.stats.stuck_events == 0
    # Half the vehicle's width (0.385 m) and a little: backing off keeps it off the wall;
    # driving on along the freest arc (no back-off) ran into it.
    assert closest[config.avoid_backoff] > 0.5
    assert closest[0.0] < 0.5
