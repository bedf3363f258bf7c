#include <cmath>
#include <string>

#include "ssma_planner/planner_config.h"

namespace ssma_planner {

namespace {
std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}
}  // namespace

std::string PlannerConfig::validate() const {
  const double r_min = vehicle.wheelbase / std::tan(vehicle.max_steering_angle);
  if (global.min_turning_radius < r_min)
    return "global/min_turning_radius: " + num(global.min_turning_radius) +
           " m is tighter than the vehicle turns (wheelbase / tan(max_steering_angle) = " + num(r_min) + " m)";
  if (teb.min_turning_radius < r_min)
    return "teb/min_turning_radius: " + num(teb.min_turning_radius) +
           " m is tighter than the vehicle turns (wheelbase / tan(max_steering_angle) = " + num(r_min) + " m)";
  if (teb.max_speed > vehicle.max_speed)
    return "teb/max_speed: " + num(teb.max_speed) + " m/s is above the vehicle's max_speed (" + num(vehicle.max_speed) + ")";
  if (global.step <= global.bin_size * std::sqrt(2.0))
    return "global/step: " + num(global.step) + " m must be longer than a bin's diagonal (" +
           num(global.bin_size * std::sqrt(2.0)) + " m), or the search stays in its bins";
  if (teb.unexplored_speed > teb.max_speed)
    return "teb/unexplored_speed: " + num(teb.unexplored_speed) + " m/s is above teb/max_speed (" + num(teb.max_speed) + ")";
  if (teb.creep_speed > teb.max_speed)
    return "teb/creep_speed: " + num(teb.creep_speed) + " m/s is above teb/max_speed (" + num(teb.max_speed) + ")";
  for (int c = 0; c < 3; ++c)
    if (c > 0 && cost.class_cost[c] >= cost.class_cost[c - 1])
      return "cost/class_cost: the costs must fall from low to high mobility";
  return "";
}

}  // namespace ssma_planner
