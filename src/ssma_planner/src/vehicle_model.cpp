#include "ssma_planner/vehicle_model.h"

#include <algorithm>
#include <cmath>

namespace ssma_planner {

namespace {
constexpr double kGravity = 9.81;

/// Force at the wheels (N) with the motor at its limit at ground speed `speed` (m/s):
/// constant torque up to the base speed, constant power above it, none past the top speed.
double motorForce(const VehicleParams& v, double speed) {
  const double stall = v.motor_max_torque * v.gear_ratio * v.driveline_efficiency / v.wheel_radius;
  const double motor_speed = std::abs(speed) / v.wheel_radius * v.gear_ratio;
  if (motor_speed >= v.motor_max_speed) return 0.0;
  if (motor_speed <= v.motor_base_speed) return stall;
  return stall * v.motor_base_speed / motor_speed;
}
}  // namespace

const char* SlopeLimits::limitedBy() const {
  if (!torque_ok) return "torque";
  if (!traction_ok) return "traction";
  return "";
}

SlopeLimits slopeLimits(const VehicleParams& v, const GroundParams& ground, double tilt_rad, double min_accel) {
  SlopeLimits s;
  s.tilt_rad = tilt_rad;
  const double weight = v.mass * kGravity;
  s.motor_force = motorForce(v, 0.0);
  s.traction_force = ground.friction * weight * std::cos(tilt_rad);
  s.resistance = weight * (std::sin(tilt_rad) + ground.rolling_resistance * std::cos(tilt_rad));
  const double needed = s.resistance + v.mass * min_accel;
  // The drive gets the lesser of what the motor gives and what the ground takes; when that is
  // short of the need, the lesser one is the limit (a motor stronger than the grip spins the
  // wheels: traction; a grip stronger than the motor stalls it: torque).
  const bool short_of_need = std::min(s.motor_force, s.traction_force) <= needed;
  s.torque_ok = !(short_of_need && s.motor_force <= s.traction_force);
  s.traction_ok = !(short_of_need && s.traction_force < s.motor_force);
  s.max_accel = std::max(0.0, (std::min(s.motor_force, s.traction_force) - s.resistance) / v.mass);
  // Braking: the wheels' brakes or the ground, whichever gives first, helped by the slope.
  const double brake = std::min(4.0 * v.brake_max_torque / v.wheel_radius, s.traction_force);
  s.max_decel = std::max(0.0, (brake + s.resistance) / v.mass);
  if (s.feasible()) {
    // The highest speed (coarse search from the top) at which the drive still has the margin.
    s.max_speed = 0.0;
    for (double speed = v.max_speed; speed > 0.0; speed -= 0.05) {
      if (std::min(motorForce(v, speed), s.traction_force) > needed) {
        s.max_speed = speed;
        break;
      }
    }
  }
  return s;
}

double steepestTilt(const VehicleParams& v, const GroundParams& ground, double min_accel) {
  if (!slopeLimits(v, ground, 0.0, min_accel).feasible()) return -1.0;
  double lo = 0.0, hi = M_PI / 2;  // feasible at lo, not at hi
  for (int i = 0; i < 50; ++i) {
    const double mid = 0.5 * (lo + hi);
    (slopeLimits(v, ground, mid, min_accel).feasible() ? lo : hi) = mid;
  }
  return lo;
}

}  // namespace ssma_planner
