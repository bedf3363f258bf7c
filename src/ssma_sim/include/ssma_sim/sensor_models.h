// Noise models of the IMU and GPS of the simulated TRACER X. ROS-free.
#pragma once

#include <Eigen/Geometry>
#include <random>

namespace ssma_sim {

/// IMU parameters (defaults here; config/sensors.yaml `imu:` overrides).
struct ImuConfig {
  double rate = 100.0;              //!< Hz
  double accel_noise = 0.03;        //!< m/s^2 white noise per sample
  double gyro_noise = 0.002;        //!< rad/s white noise per sample
  double accel_bias = 0.05;         //!< m/s^2 turn-on bias standard deviation
  double gyro_bias = 0.002;         //!< rad/s turn-on bias standard deviation
  double accel_bias_walk = 0.001;   //!< m/s^2/sqrt(s)
  double gyro_bias_walk = 0.0001;   //!< rad/s/sqrt(s)
  double mount_x = 0.0;             //!< m, imu_link in base_link
  double mount_y = 0.0;
  double mount_z = 0.10;
};

/// GPS parameters (config/sensors.yaml `gps:`).
struct GpsConfig {
  double rate = 5.0;             //!< Hz
  double noise = 0.5;            //!< m horizontal standard deviation
  double latitude = 46.8139;     //!< deg at the map origin
  double longitude = -71.2080;   //!< deg
  double altitude = 120.0;       //!< m
};

/// One IMU reading (REP 145: specific force, gravity included, in imu_link).
struct ImuSample {
  Eigen::Quaterniond orientation{1, 0, 0, 0};  //!< imu_link in map (an AHRS estimate)
  Eigen::Vector3d angular_velocity{0, 0, 0};   //!< rad/s
  Eigen::Vector3d linear_acceleration{0, 0, 0};  //!< m/s^2
};

/// Adds white noise and a random-walk bias to true IMU readings.
class ImuNoise {
 public:
  ImuNoise(const ImuConfig& config, uint64_t seed);
  /// Corrupts `sample` in place; `dt` is the time since the last sample.
  void apply(ImuSample* sample, double dt);

 private:
  ImuConfig config_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  Eigen::Vector3d accel_bias_;
  Eigen::Vector3d gyro_bias_;
};

/// A GPS fix: WGS-84 latitude/longitude in degrees, altitude in m.
struct GpsFix {
  double latitude = 0, longitude = 0, altitude = 0;
  double horizontal_sigma = 0;  //!< m
};

/// Map-frame position -> GPS fix with noise (local tangent plane around the origin).
class GpsModel {
 public:
  GpsModel(const GpsConfig& config, uint64_t seed);
  GpsFix fix(const Eigen::Vector3d& position_map);

 private:
  GpsConfig config_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
};

}  // namespace ssma_sim
