"""Tests of the driver's configs and of driver_node's control ticks: parameters checked
and named by the key the user sets, driver.yaml plus the simulator's parameters make the
node's configs, and each control tick is served by the newest odometry at it. The driving
itself: test_driver.py."""

import dataclasses
import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "python"))

from ssma_sim.driver import (
    SIM_PARAMS,
    DriverConfig,
    DriverNodeConfig,
    node_configs,
)
from ssma_sim.params import ConfigError, load_config


@pytest.mark.parametrize(
    ("values", "key"),
    [
        ({"cruise_speed": "fast"}, "cruise_speed"),
        ({"cruise_speed": True}, "cruise_speed"),
        ({"teeth_per_direction": 2.5}, "teeth_per_direction"),
        ({"cruise_sped": 1.0}, "cruise_sped"),
        ({"recovery_timeout": -1.0}, "recovery_timeout"),
        ({"goal_max_distance": 10.0}, "goal_max_distance"),
        ({"cruise_speed": 4.0}, "cruise_speed"),
        ({"stuck_min_command": 0.8}, "stuck_min_command"),
        ({"goal_margin": 60.0}, "goal_margin"),
        ({"lookahead": float("nan")}, "lookahead"),
    ],
)
def test_load_config_names_the_bad_key(values, key):
    with pytest.raises(ConfigError) as error:
        load_config(DriverConfig, values)
    assert error.value.key == key
    assert str(error.value).startswith(key + ":")


def test_load_config_accepts_ints_for_floats():
    config = load_config(DriverConfig, {"cruise_speed": 1, "seed": 9})
    assert config.cruise_speed == 1.0 and isinstance(config.cruise_speed, float)
    assert config.seed == 9
    assert config.recovery_timeout == DriverConfig().recovery_timeout


SIM = {
    "/sim/world/size_x": 80,
    "/sim/world/size_y": 60.0,
    "/sim/vehicle/wheelbase": 0.9,
    "/sim/vehicle/max_steering_angle": 0.5,
    "/sim/vehicle/max_speed": 3.0,
}


def test_driver_yaml_and_the_sim_make_the_node_configs():
    yaml = pytest.importorskip("yaml")
    path = pathlib.Path(__file__).resolve().parents[3] / "config" / "driver.yaml"
    private = dict(yaml.safe_load(path.read_text()), seed=11)
    node, driver = node_configs(private, SIM)
    assert node == DriverNodeConfig(rate=20.0, reset_timeout=10.0)
    assert (driver.world_size_x, driver.world_size_y, driver.seed) == (80.0, 60.0, 11)
    assert driver.recovery_timeout == 12.0 and driver.resets_after_giveups == 1
    # Every key of driver.yaml is a parameter of the node or of the driver.
    assert set(private) <= {f.name for f in dataclasses.fields(DriverConfig)} | {
        f.name for f in dataclasses.fields(DriverNodeConfig)
    }


@pytest.mark.parametrize(
    ("private", "sim", "key"),
    [
        ({"cruise_speed": "fast"}, SIM, "~cruise_speed"),
        ({"rate": 0.0}, SIM, "~rate"),
        ({"rate": "20"}, SIM, "~rate"),
        ({"cruise_sped": 1.0}, SIM, "~cruise_sped"),
        ({"wheelbase": 1.0}, SIM, "~wheelbase"),
        ({}, {k: v for k, v in SIM.items() if "max_speed" not in k}, "/sim/vehicle/max_speed"),
        ({}, dict(SIM, **{"/sim/vehicle/wheelbase": -0.9}), "/sim/vehicle/wheelbase"),
        ({}, dict(SIM, **{"/sim/world/size_x": "big"}), "/sim/world/size_x"),
        ({"goal_margin": 31.0}, SIM, "~goal_margin"),  # the 60 m world has 30 m each side
    ],
)
def test_node_configs_name_the_parameter(private, sim, key):
    with pytest.raises(ConfigError) as error:
        node_configs(private, sim)
    assert error.value.key == key
    assert set(SIM_PARAMS.values()) == set(SIM)


def test_control_ticks_are_served_by_the_newest_odometry_at_each_tick():
    from ssma_sim.driver import ControlTicks, TimeMovedBackwards

    ticks = ControlTicks(0.05, 0.02)  # 20 Hz control on 50 Hz odometry
    served = {round(s, 2): ticks.due(s) for s in [0.02 * k for k in range(1, 16)]}
    # 0.05 from 0.04 (0.04 <= 0.05 < 0.06), 0.10 from 0.10, 0.15 from 0.14, 0.20 from 0.20, ...
    assert {s: [round(t, 2) for t in v] for s, v in served.items() if v} == {
        0.04: [0.05],
        0.1: [0.1],
        0.14: [0.15],
        0.2: [0.2],
        0.24: [0.25],
        0.3: [0.3],
    }
    # No tick drifts: the 6000th is k * period exactly, served once.
    long = ControlTicks(0.05, 0.02)
    all_ticks = [t for k in range(1, 15001) for t in long.due(k * 0.02)]
    assert len(all_ticks) == 6000 and all_ticks[-1] == 6000 * 0.05
    assert all(b > a for a, b in zip(all_ticks, all_ticks[1:]))
    # A gap in the odometry skips the ticks it held; time going back is refused.
    gap = ControlTicks(0.05, 0.02)
    assert gap.due(0.04) == [0.05] and gap.due(0.30) == [pytest.approx(0.30)]
    with pytest.raises(TimeMovedBackwards):
        gap.due(0.10)
    with pytest.raises(ValueError):
        ControlTicks(0.0, 0.02)
