// The SSMA simulation: world, physics, TRACER X, drive-by-wire and sensor timing.
// ROS-free: the node converts messages and calls it; time is the sim's own.
#pragma once

#include <Eigen/Geometry>
#include <memory>
#include <string>
#include <vector>

#include "ssma_sim/camera_model.h"
#include "ssma_sim/physics_world.h"
#include "ssma_sim/raycast_vehicle.h"
#include "ssma_sim/sensor_models.h"
#include "ssma_sim/world.h"

namespace ssma_sim {

/// Simulation loop parameters (config/sim.yaml).
struct SimConfig {
  double physics_rate = 400.0;         //!< Hz of the fixed physics step
  double clock_rate = 100.0;           //!< Hz of /clock
  double real_time_factor = 0.0;       //!< 0 as fast as possible, k: k times real time
  bool publish_ground_truth_tf = true;  //!< publish odom->base_link from ground truth
  double stop_after = 0.0;             //!< s of sim time, then stop (0 never)
  /// Strict lockstep with a driver, s of sim time of its control period (0: off). A command
  /// stamped t (computed from the sensors of t) acts at t + lockstep, one period of actuation
  /// delay, and at every multiple of the period the node holds the sim until it has the
  /// command that acts then: the driver computes while the sim simulates, and the same seed
  /// and config give the same run on any load. A whole number of physics steps. Engages
  /// with the driver's ready message (a command stamped 0, the one acting at the first tick).
  double lockstep = 0.0;
  /// s of wall time a tick waits for a connected but silent driver before the sim runs on
  /// without it (counted; such a run does not repeat exactly). A driver whose publisher
  /// disconnects is not waited for at all: the watchdog brakes the vehicle.
  double lockstep_timeout = 30.0;
  /// With lockstep: s of wall time to wait, before the first step, for the driver's ready
  /// message (the clock stays at 0 meanwhile, so the drive starts at the same sim time).
  double lockstep_start_timeout = 30.0;
  std::string spawn = "origin";        //!< origin | random
};

/// Sensor rates and models (config/sensors.yaml).
struct SensorConfig {
  ImuConfig imu;
  double state_rate = 50.0;  //!< Hz of /vehicle/state
  double odom_rate = 50.0;   //!< Hz of /ground_truth/odom
  GpsConfig gps;
  CameraConfig camera;
};

/// Everything the simulator is configured with.
struct SimulatorConfig {
  SimConfig sim;
  WorldConfig world;
  std::vector<TerrainType> terrain_types;
  VehicleConfig vehicle;
  SensorConfig sensors;
};

/// A drive-by-wire command (ssma_msgs/DriveCommand without the header).
struct DriveCommand {
  enum Mode { Speed = 0, Raw = 1 };
  Mode mode = Speed;
  double speed = 0.0;        //!< m/s, Speed mode
  double steering = 0.0;     //!< rad
  double accelerator = 0.0;  //!< [0, 1], Raw mode
  int direction = 0;         //!< -1, 0, +1, Raw mode
  double brake = 0.0;        //!< [0, 1], Raw mode
  /// False when a field is NaN/inf or out of its range.
  bool valid() const;
};

/// Which outputs are due after a step.
struct SensorEvents {
  bool clock = false, imu = false, state = false, odom = false, gps = false, camera = false;
};

/// The proprioceptive state the vehicle reports (ssma_msgs/VehicleState).
struct VehicleStateSample {
  double motor_torque = 0, motor_current = 0, battery_voltage = 0, motor_speed = 0;
  double accelerator = 0, brake = 0, steering = 0, speed = 0;
  int direction = 0;
  std::array<double, 4> wheel_rpm{}, travel{}, slip{}, sinkage{};
  std::array<bool, 4> contact{};
};

class Simulator {
 public:
  /// Generates the world from config.world and config.terrain_types.
  explicit Simulator(const SimulatorConfig& config);
  /// Simulates a given world (a hand-made one in tests, a saved one in replays).
  Simulator(const SimulatorConfig& config, World world);

  /// Advances one physics step and tells which outputs are due at the new time.
  SensorEvents step();
  double time() const { return static_cast<double>(steps_) / config_.sim.physics_rate; }
  uint64_t steps() const { return steps_; }

  /// Accepts a command at the current sim time; returns false (and changes nothing) if it is invalid.
  bool command(const DriveCommand& cmd);
  /// Puts the vehicle at rest at (x, y, yaw), or at a random free pose when `random`.
  /// Returns false with `message` when the pose is outside, blocked or too steep.
  bool reset(bool random, double x, double y, double yaw, std::string* message);

  const World& world() const { return world_; }
  const RaycastVehicle& vehicle() const { return *vehicle_; }
  const CameraModel& camera() const { return camera_; }
  const SimulatorConfig& config() const { return config_; }
  Eigen::Isometry3d baseToImu() const;
  /// The newest IMU sample (valid when SensorEvents::imu was set).
  const ImuSample& imu() const { return imu_; }
  VehicleStateSample vehicleState() const;
  GpsFix gpsFix();
  /// camera_optical_frame in map now.
  Eigen::Isometry3d cameraPose() const;
  /// True while no valid command arrived for command_timeout s and the vehicle brakes.
  bool watchdogActive() const;

 private:
  void applyDriveInput(double dt);
  static int period(double physics_rate, double rate);

  SimulatorConfig config_;
  World world_;
  std::unique_ptr<PhysicsWorld> physics_;
  std::unique_ptr<RaycastVehicle> vehicle_;
  CameraModel camera_;
  ImuNoise imu_noise_;
  GpsModel gps_;
  std::mt19937_64 reset_rng_;
  uint64_t steps_ = 0;
  int clock_period_, imu_period_, state_period_, odom_period_, gps_period_, camera_period_;
  DriveCommand command_;
  double command_time_ = -1e9;
  double speed_integral_ = 0.0;
  ImuSample imu_;
  Eigen::Vector3d imu_velocity_start_{0, 0, 0};
  Eigen::Vector3d gyro_sum_{0, 0, 0};
  int gyro_count_ = 0;
};

}  // namespace ssma_sim
