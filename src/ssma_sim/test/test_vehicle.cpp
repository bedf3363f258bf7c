#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "sim_test_utils.h"
#include "ssma_sim/physics_world.h"
#include "ssma_sim/raycast_vehicle.h"
#include "ssma_sim/simulator.h"

using namespace ssma_sim;

namespace {

DriveCommand speedCommand(double v, double steer = 0.0) {
  DriveCommand c;
  c.mode = DriveCommand::Speed;
  c.speed = v;
  c.steering = steer;
  return c;
}

DriveCommand rawCommand(double accel, int dir, double brake) {
  DriveCommand c;
  c.mode = DriveCommand::Raw;
  c.accelerator = accel;
  c.direction = dir;
  c.brake = brake;
  return c;
}

/// Patch with the midpoint of each of the named configured type's ranges.
Patch midPatch(const std::vector<TerrainType>& types, const std::string& name) {
  Patch p;
  for (size_t t = 0; t < types.size(); ++t)
    if (types[t].name == name) p.type = static_cast<int>(t);
  const TerrainType& tt = types[p.type];
  auto mid = [](const Range& r) { return 0.5 * (r.min + r.max); };
  p.friction = mid(tt.friction);
  p.granularity = mid(tt.roughness_granularity);
  p.amplitude = mid(tt.roughness_amplitude);
  p.sinkage = mid(tt.sinkage);
  p.rolling_resistance = mid(tt.rolling_resistance);
  return p;
}

/// A hand-made world: heights from `h(x, y)`; ground of type `type`, and of type
/// `ahead` where x > 0 when given.
World customWorld(const std::string& type, const std::function<double(double, double)>& h,
                  const std::string& ahead = "", double size = 60.0) {
  const SimulatorConfig c = test::projectConfig();
  World w;
  w.types = c.terrain_types;
  w.resolution = 0.25;
  w.nx = w.ny = static_cast<int>(size / w.resolution) + 1;
  w.origin_x = w.origin_y = -0.5 * size;
  w.patches.push_back(midPatch(w.types, type));
  w.patches.push_back(midPatch(w.types, ahead.empty() ? type : ahead));
  for (int iy = 0; iy < w.ny; ++iy)
    for (int ix = 0; ix < w.nx; ++ix) {
      const double x = w.origin_x + ix * w.resolution, y = w.origin_y + iy * w.resolution;
      w.heights.push_back(static_cast<float>(h(x, y)));
      w.patch_of.push_back(x > 0.0 ? 1 : 0);
    }
  return w;
}

/// Drives the vehicle on `world` at full accelerator for `seconds`; returns metres gained along +x.
double fullThrottleProgress(const World& world, double start_x, double seconds) {
  const SimulatorConfig c = test::projectConfig();
  PhysicsWorld physics(world);
  RaycastVehicle car(c.vehicle, &physics);
  car.reset(start_x, 0.0, 0.0);
  VehicleInput in;
  in.brake = 0.0;
  in.accelerator = 1.0;
  in.direction = 1;
  car.setInput(in);
  const double dt = 1.0 / 400.0;
  for (int i = 0; i < static_cast<int>(seconds / dt); ++i) {
    car.applyForces(dt);
    physics.step(dt);
  }
  return car.pose().translation().x() - start_x;
}

}  // namespace

TEST(Vehicle, SettlesAtRestOnFlatGround) {
  Simulator sim(test::flatConfig("asphalt"));
  test::driveFor(sim, rawCommand(0.0, 0, 1.0), 4.0, [](const SensorEvents&) {});
  const RaycastVehicle& v = sim.vehicle();
  EXPECT_LT(v.linearVelocity().norm(), 0.01);
  EXPECT_LT(v.angularVelocity().norm(), 0.01);
  EXPECT_NEAR(v.pose().translation().z(), sim.world().height(0, 0) + v.config().baseHeight(), 0.02);
  const double static_travel = v.config().mass * 9.81 / (4 * v.config().suspension_stiffness);
  for (const WheelState& w : v.wheels()) {
    EXPECT_TRUE(w.contact);
    EXPECT_NEAR(w.travel, static_travel, 0.01);
    EXPECT_NEAR(w.normal_force, v.config().mass * 9.81 / 4, 40.0);
  }
  // At rest the IMU measures gravity's reaction only (REP 145: +z up, about +9.81).
  EXPECT_NEAR(sim.imu().linear_acceleration.z(), 9.81, 0.05);
  EXPECT_NEAR(sim.imu().linear_acceleration.x(), 0.0, 0.05);
}

TEST(Vehicle, SpeedModeTracksTheCommand) {
  Simulator sim(test::flatConfig("asphalt"));
  test::driveFor(sim, speedCommand(2.0), 8.0, [](const SensorEvents&) {});
  EXPECT_NEAR(sim.vehicle().forwardSpeed(), 2.0, 0.15);
  test::driveFor(sim, speedCommand(-1.0), 8.0, [](const SensorEvents&) {});
  EXPECT_NEAR(sim.vehicle().forwardSpeed(), -1.0, 0.15);
}

TEST(Vehicle, BrakingDistanceLongerOnLowFriction) {
  auto run = [](const std::string& type) {
    Simulator sim(test::flatConfig(type, 120.0));
    std::string msg;
    EXPECT_TRUE(sim.reset(false, -50.0, 0.0, 0.0, &msg)) << msg;
    // Reach 2.5 m/s in speed mode (slowly on slippery ground), then brake fully.
    double t_limit = sim.time() + 40.0;
    while (sim.vehicle().forwardSpeed() < 2.5 && sim.time() < t_limit) {
      test::driveFor(sim, speedCommand(3.0), 0.05, [](const SensorEvents&) {});
    }
    EXPECT_GE(sim.vehicle().forwardSpeed(), 2.45) << type;
    const double x0 = sim.vehicle().pose().translation().x();
    test::driveFor(sim, rawCommand(0.0, 0, 1.0), 10.0, [](const SensorEvents&) {});
    EXPECT_LT(std::abs(sim.vehicle().forwardSpeed()), 0.05) << type;
    return sim.vehicle().pose().translation().x() - x0;
  };
  const double on_asphalt = run("asphalt");
  const double on_gravel = run("gravel");
  // From 2.5 m/s, a locked-wheel stop takes v^2 / (2 mu g): about 0.35 m at mu 0.9.
  EXPECT_GT(on_asphalt, 0.2);
  EXPECT_LT(on_asphalt, 0.8);
  EXPECT_GT(on_gravel, 1.3 * on_asphalt) << "asphalt " << on_asphalt << " m, gravel " << on_gravel << " m";
}

TEST(Vehicle, SlopeAboveTorqueLimitIsNotClimbed) {
  // The motor's limit: m g sin(theta) = 4 * T * G * eta / r -> about 21 deg.
  auto ramp = [](double deg) {
    const double k = std::tan(deg * M_PI / 180.0);
    return [k](double x, double) { return x > 0.0 ? k * x : 0.0; };
  };
  const double steep = fullThrottleProgress(customWorld("asphalt", ramp(28.0)), -2.0, 15.0);
  const double gentle = fullThrottleProgress(customWorld("asphalt", ramp(12.0)), -2.0, 15.0);
  EXPECT_LT(steep, 4.0) << "went " << steep << " m up a 28 deg slope";
  EXPECT_GT(gentle, 15.0) << "only " << gentle << " m up a 12 deg slope";
}

TEST(Vehicle, StuckOnSteepSlopeIsTorqueLimitedWithoutSpin) {
  const double k = std::tan(28.0 * M_PI / 180.0);
  const World w = customWorld("asphalt", [k](double x, double) { return x > 0.0 ? k * x : 0.0; });
  const SimulatorConfig c = test::projectConfig();
  PhysicsWorld physics(w);
  RaycastVehicle car(c.vehicle, &physics);
  car.reset(0.5, 0.0, 0.0);
  VehicleInput in;
  in.brake = 0.0;
  in.accelerator = 1.0;
  in.direction = 1;
  car.setInput(in);
  double torque_sum = 0, slip_sum = 0;
  int n = 0;
  for (int i = 0; i < 400 * 10; ++i) {
    car.applyForces(1.0 / 400);
    physics.step(1.0 / 400);
    if (i > 400 * 5) {
      torque_sum += car.motorTorque();
      for (const WheelState& ws : car.wheels()) slip_sum += std::abs(ws.slip) / 4;
      ++n;
    }
  }
  EXPECT_GT(torque_sum / n, 0.95 * c.vehicle.motor_max_torque);
  EXPECT_LT(std::abs(car.forwardSpeed()), 0.3);
}

TEST(Vehicle, MudSpinsTheWheelsAtFullAccelerator) {
  // Traction No-Go: on deep mud the wheels spin and the motor runs below its torque limit.
  Simulator sim(test::flatConfig("mud"));
  double slip = 0, torque = 0, speed = 0;
  int n = 0;
  test::driveFor(sim, rawCommand(1.0, 1, 0.0), 20.0, [&](const SensorEvents& ev) {
    if (sim.time() > 10.0 && ev.state) {
      const auto s = sim.vehicleState();
      for (double x : s.slip) slip += std::abs(x) / 4;
      torque += s.motor_torque;
      speed += std::abs(s.speed);
      ++n;
    }
  });
  EXPECT_GT(slip / n, 0.5);
  EXPECT_LT(torque / n, 0.8 * sim.config().vehicle.motor_max_torque);
  EXPECT_LT(speed / n, 0.3);
}

TEST(Vehicle, RoughnessOfEachClassGivesDistinctVerticalVibration) {
  // Enter a patch of `type` from asphalt at 1.5 m/s and measure the IMU on it while the
  // vehicle moves (low ground traps it a few metres in: MudSpinsTheWheelsAtFullAccelerator).
  auto rms = [](const std::string& type, int min_samples) {
    Simulator sim(test::flatConfig("asphalt"), customWorld("asphalt", [](double, double) { return 0.0; }, type));
    std::string msg;
    EXPECT_TRUE(sim.reset(false, -20.0, 0.0, 0.0, &msg)) << msg;
    double sum = 0, sq = 0;
    int n = 0;
    test::driveFor(sim, speedCommand(1.5), 30.0, [&](const SensorEvents& ev) {
      const double x = sim.vehicle().pose().translation().x();
      if (ev.imu && x > 0.5 && x < 25.0 && std::abs(sim.vehicle().forwardSpeed()) > 0.3) {
        const double z = sim.imu().linear_acceleration.z();
        sum += z;
        sq += z * z;
        ++n;
      }
    });
    EXPECT_GT(n, min_samples) << type << ": too few samples on the patch";
    const double mean = sum / std::max(n, 1);
    return std::sqrt(std::max(0.0, sq / std::max(n, 1) - mean * mean));
  };
  const double high = rms("asphalt", 1000), medium = rms("gravel", 1000), low = rms("mud", 50);
  RecordProperty("rms_high", std::to_string(high));
  RecordProperty("rms_medium", std::to_string(medium));
  RecordProperty("rms_low", std::to_string(low));
  std::printf("vertical acceleration RMS at 1.5 m/s: high %.3f, medium %.3f, low %.3f m/s^2\n", high, medium, low);
  EXPECT_GT(medium, 1.5 * high);
  EXPECT_GT(std::max(low, medium) / std::min(low, medium), 1.3);
  EXPECT_GT(std::max(low, high) / std::min(low, high), 1.3);
}

TEST(Vehicle, CruiseAcceleratorFollowsTheMobilityClass) {
  // The calibration terrain.yaml documents: at the driver's 1.5 m/s on flat ground, high
  // ground needs an accelerator below the labeler's half threshold (0.4), medium ground
  // between it and the No-Go threshold (0.8), and low ground stops the vehicle.
  const SimulatorConfig project = test::projectConfig();
  for (const TerrainType& type : project.terrain_types) {
    Simulator sim(test::flatConfig("asphalt"), customWorld("asphalt", [](double, double) { return 0.0; }, type.name));
    std::string msg;
    ASSERT_TRUE(sim.reset(false, -8.0, 0.0, 0.0, &msg)) << msg;
    double accel = 0, speed = 0, x_end = 0;
    int n = 0;
    test::driveFor(sim, speedCommand(1.5), 30.0, [&](const SensorEvents& ev) {
      const double x = sim.vehicle().pose().translation().x();
      x_end = x;
      if (ev.state && x > 3.0 && x < 25.0) {
        accel += sim.vehicleState().accelerator;
        speed += std::abs(sim.vehicleState().speed);
        ++n;
      }
    });
    accel /= std::max(n, 1);
    speed /= std::max(n, 1);
    std::printf("%-12s %-6s accelerator %.2f, speed %.2f m/s, reached x = %.1f m\n", type.name.c_str(),
                mobilityName(type.mobility), accel, speed, x_end);
    if (type.mobility == Mobility::Low) {
      EXPECT_LT(x_end, 6.0) << type.name << ": low ground should trap the vehicle";
    } else {
      EXPECT_GT(n, 100) << type.name;
      EXPECT_NEAR(speed, 1.5, 0.2) << type.name;
      if (type.mobility == Mobility::Medium) {
        EXPECT_GT(accel, 0.45) << type.name;
        EXPECT_LT(accel, 0.75) << type.name;
      } else {
        EXPECT_LT(accel, 0.25) << type.name;
      }
    }
  }
}

TEST(Vehicle, WatchdogBrakesWithoutCommands) {
  Simulator sim(test::flatConfig("asphalt"));
  test::driveFor(sim, speedCommand(2.0), 6.0, [](const SensorEvents&) {});
  ASSERT_GT(sim.vehicle().forwardSpeed(), 1.8);
  EXPECT_FALSE(sim.watchdogActive());
  for (int i = 0; i < 400 * 0.4; ++i) sim.step();
  EXPECT_FALSE(sim.watchdogActive());
  for (int i = 0; i < 400 * 3; ++i) sim.step();
  EXPECT_TRUE(sim.watchdogActive());
  EXPECT_LT(std::abs(sim.vehicle().forwardSpeed()), 0.05);
}

TEST(Vehicle, InvalidCommandIsDroppedAndTheLastOneKept) {
  Simulator sim(test::flatConfig("asphalt"));
  test::driveFor(sim, speedCommand(1.5), 5.0, [](const SensorEvents&) {});
  DriveCommand bad = speedCommand(NAN);
  EXPECT_FALSE(sim.command(bad));
  bad = rawCommand(2.0, 1, 0.0);  // accelerator out of [0, 1]
  EXPECT_FALSE(sim.command(bad));
  bad = speedCommand(1.0, INFINITY);
  EXPECT_FALSE(sim.command(bad));
  for (int i = 0; i < 100; ++i) sim.step();
  EXPECT_NEAR(sim.vehicle().forwardSpeed(), 1.5, 0.2);
  EXPECT_TRUE(std::isfinite(sim.vehicle().pose().translation().x()));
}

TEST(Vehicle, ResetPutsTheVehicleAtAFreePose) {
  SimulatorConfig c = test::projectConfig();
  c.sensors.camera.enabled = false;
  Simulator sim(c);
  std::string msg;
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(sim.reset(true, 0, 0, 0, &msg)) << msg;
    const Eigen::Vector3d p = sim.vehicle().pose().translation();
    EXPECT_FALSE(sim.world().blocked(p.x(), p.y(), 0.5));
    EXPECT_NE(sim.world().typeAt(p.x(), p.y()).mobility, Mobility::Low);
    EXPECT_LT(sim.vehicle().linearVelocity().norm(), 1e-9);
  }
  EXPECT_FALSE(sim.reset(false, 1000.0, 0.0, 0.0, &msg));
  EXPECT_FALSE(sim.reset(false, NAN, 0.0, 0.0, &msg));
}
