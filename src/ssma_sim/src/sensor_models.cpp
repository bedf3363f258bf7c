#include "ssma_sim/sensor_models.h"

#include <cmath>

namespace ssma_sim {

ImuNoise::ImuNoise(const ImuConfig& config, uint64_t seed) : config_(config), rng_(seed ^ 0x1A2B3C4DULL) {
  for (int i = 0; i < 3; ++i) {
    accel_bias_[i] = config_.accel_bias * normal_(rng_);
    gyro_bias_[i] = config_.gyro_bias * normal_(rng_);
  }
}

void ImuNoise::apply(ImuSample* s, double dt) {
  const double sq = std::sqrt(std::max(dt, 0.0));
  for (int i = 0; i < 3; ++i) {
    accel_bias_[i] += config_.accel_bias_walk * sq * normal_(rng_);
    gyro_bias_[i] += config_.gyro_bias_walk * sq * normal_(rng_);
    s->linear_acceleration[i] += accel_bias_[i] + config_.accel_noise * normal_(rng_);
    s->angular_velocity[i] += gyro_bias_[i] + config_.gyro_noise * normal_(rng_);
  }
}

GpsModel::GpsModel(const GpsConfig& config, uint64_t seed) : config_(config), rng_(seed ^ 0x5E6F7A8BULL) {}

GpsFix GpsModel::fix(const Eigen::Vector3d& p) {
  constexpr double kEarthRadius = 6378137.0;
  const double east = p.x() + config_.noise * normal_(rng_);
  const double north = p.y() + config_.noise * normal_(rng_);
  GpsFix f;
  const double lat0 = config_.latitude * M_PI / 180.0;
  f.latitude = config_.latitude + north / kEarthRadius * 180.0 / M_PI;
  f.longitude = config_.longitude + east / (kEarthRadius * std::cos(lat0)) * 180.0 / M_PI;
  f.altitude = config_.altitude + p.z() + 2.0 * config_.noise * normal_(rng_);
  f.horizontal_sigma = config_.noise;
  return f;
}

}  // namespace ssma_sim
