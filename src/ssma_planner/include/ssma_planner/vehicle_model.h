// What the vehicle can do on a slope: the motor's torque limit and the ground's traction
// against gravity and rolling resistance (a quasi-static model of the simulator's drive).
#pragma once

#include "ssma_planner/planner_config.h"

namespace ssma_planner {

/// The vehicle driving straight up a slope of one ground.
struct SlopeLimits {
  double tilt_rad = 0.0;
  double motor_force = 0.0;     //!< N at the wheels, the motor at its torque limit (low speed)
  double traction_force = 0.0;  //!< N the ground can take: mu m g cos(tilt)
  double resistance = 0.0;      //!< N to hold speed: m g (sin(tilt) + c_rr cos(tilt))
  /// Whether the drive (the lesser of motor and traction) beats the resistance plus margin;
  /// when it does not, the lesser of the two is the one that is not ok.
  bool torque_ok = false;       //!< not stalled by the motor's torque limit
  bool traction_ok = false;     //!< not spinning the wheels
  double max_accel = 0.0;       //!< m/s^2 forward, min(motor, traction) less resistance, over m
  double max_decel = 0.0;       //!< m/s^2 of braking the ground allows
  double max_speed = 0.0;       //!< m/s the drive holds (motor power, the vehicle's max_speed)
  /// The vehicle holds and accelerates on this ground at this tilt.
  bool feasible() const { return torque_ok && traction_ok; }
  /// "torque" when the motor stalls, "traction" when the wheels spin, "" when feasible.
  const char* limitedBy() const;
};

/// The limits at `tilt_rad` (uphill, >= 0) on `ground`; `min_accel` (m/s^2) is the margin
/// a feasible drive needs beyond holding its speed.
SlopeLimits slopeLimits(const VehicleParams& v, const GroundParams& ground, double tilt_rad, double min_accel);

/// The steepest uphill tilt (rad) the vehicle holds on `ground` (negative when it cannot hold
/// even the flat: the ground's rolling resistance is beyond its traction).
double steepestTilt(const VehicleParams& v, const GroundParams& ground, double min_accel);

}  // namespace ssma_planner
