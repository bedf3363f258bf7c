// Shared set-up for the simulator's gtests: the project's config, flattened worlds.
#pragma once

#include <string>

#include "ssma_sim/config_loader.h"

namespace ssma_sim::test {

/// The project's own config/ (as the launch files load it).
inline SimulatorConfig projectConfig() { return loadSimulatorConfigDir(SSMA_CONFIG_DIR); }

/// A flat world of one terrain type, no obstacles, camera off, noiseless IMU.
inline SimulatorConfig flatConfig(const std::string& type, double size = 60.0) {
  SimulatorConfig c = projectConfig();
  c.world.single_type = type;
  c.world.size_x = c.world.size_y = size;
  c.world.hill_amplitude = 0.0;
  c.world.steep_mounds = 0;
  c.world.trees = c.world.rocks = 0;
  c.sensors.camera.enabled = false;
  c.sensors.imu.accel_noise = c.sensors.imu.gyro_noise = 0.0;
  c.sensors.imu.accel_bias = c.sensors.imu.gyro_bias = 0.0;
  c.sensors.imu.accel_bias_walk = c.sensors.imu.gyro_bias_walk = 0.0;
  c.sim.spawn = "origin";
  return c;
}

/// Steps `sim` for `seconds` of sim time, re-sending `cmd` at 20 Hz like a driver would.
template <typename Sim, typename Cmd, typename Fn>
void driveFor(Sim& sim, const Cmd& cmd, double seconds, Fn&& each_step) {
  const double end = sim.time() + seconds;
  double next_cmd = sim.time();
  while (sim.time() < end) {
    if (sim.time() >= next_cmd) {
      sim.command(cmd);
      next_cmd += 0.05;
    }
    const auto ev = sim.step();
    each_step(ev);
  }
}

}  // namespace ssma_sim::test
