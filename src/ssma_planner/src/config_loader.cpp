#include "ssma_planner/config_loader.h"

#include <cmath>

namespace ssma_planner {

using ssma_config::YamlReader;

namespace {
/// The reader of another component's file loaded under `key` (vehicle.yaml, driver.yaml): the
/// keys the planner does not read are that component's, so none is rejected.
YamlReader sharedFile(YamlReader& r, const std::string& key) {
  const YAML::Node node = r.child(key);
  YamlReader s(node, r.name(key));
  if (node && node.IsMap())
    for (const auto& kv : node) s.allow(kv.first.as<std::string>());
  return s;
}
}  // namespace

std::array<GroundParams, 3> groundFromTerrainTypes(const YAML::Node& types, const std::array<GroundParams, 3>& fallback) {
  std::array<GroundParams, 3> out = fallback;
  if (!types || types.IsNull()) return out;
  if (!types.IsSequence()) throw ConfigError("terrain_types: expected a list of terrain types");
  std::array<double, 3> mu{}, rr{};
  std::array<int, 3> n{};
  for (size_t i = 0; i < types.size(); ++i) {
    const YAML::Node t = types[i];
    const std::string where = "terrain_types[" + std::to_string(i) + "]";
    if (!t.IsMap() || !t["mobility"]) throw ConfigError(where + ": expected a map with a mobility");
    const std::string m = t["mobility"].as<std::string>("");
    const int c = m == "low" ? kLow : (m == "medium" ? kMedium : (m == "high" ? kHigh : -1));
    if (c < 0) throw ConfigError(where + "/mobility: expected low, medium or high, got '" + m + "'");
    auto middle = [&](const char* key) {
      const YAML::Node r = t[key];
      if (!r || !r.IsSequence() || r.size() != 2) throw ConfigError(where + "/" + key + ": expected [min, max]");
      double a, b;
      try {
        a = r[0].as<double>();
        b = r[1].as<double>();
      } catch (const YAML::Exception&) {
        throw ConfigError(where + "/" + key + ": expected [min, max] numbers");
      }
      if (!std::isfinite(a) || !std::isfinite(b) || a > b || a < 0)
        throw ConfigError(where + "/" + key + ": expected 0 <= min <= max");
      return 0.5 * (a + b);
    };
    mu[c] += middle("friction");
    rr[c] += middle("rolling_resistance");
    ++n[c];
  }
  for (int c = 0; c < 3; ++c)
    if (n[c] > 0) out[c] = {mu[c] / n[c], rr[c] / n[c]};
  return out;
}

void loadPlannerConfig(const YAML::Node& root, PlannerConfig* config, RecoveryConfig* recovery,
                       const std::set<std::string>& other_keys, std::vector<ConfigOverride>* overrides) {
  PlannerConfig c;
  RecoveryConfig rc;
  YamlReader r(root, "", overrides);
  for (const auto& k : other_keys) r.allow(k);

  {  // vehicle/: config/vehicle.yaml (its other keys are the simulator's)
    YamlReader v = sharedFile(r, "vehicle");
    VehicleParams& p = c.vehicle;
    v.positive("length", &p.length, 20.0);
    v.positive("width", &p.width, 20.0);
    v.positive("mass", &p.mass, 1e5);
    v.positive("wheelbase", &p.wheelbase, 20.0);
    v.positive("track", &p.track, 20.0);
    v.positive("wheel_radius", &p.wheel_radius, 5.0);
    v.positive("motor_max_torque", &p.motor_max_torque, 1e4);
    v.positive("motor_base_speed", &p.motor_base_speed, 1e5);
    v.positive("motor_max_speed", &p.motor_max_speed, 1e5);
    v.positive("gear_ratio", &p.gear_ratio, 1e3);
    v.number("driveline_efficiency", &p.driveline_efficiency, 0.01, 1.0);
    v.positive("brake_max_torque", &p.brake_max_torque, 1e5);
    v.number("max_steering_angle", &p.max_steering_angle, 0.01, 1.5);
    v.positive("max_speed", &p.max_speed, 100.0);
  }
  c.cost.ground = groundFromTerrainTypes(r.child("terrain_types"), c.cost.ground);

  {
    YamlReader s = r.sub("cost");
    CostParams& p = c.cost;
    s.triple("class_cost", &p.class_cost, 0.0, 100.0, "[low, medium, high] costs in [0, 100]");
    std::string unknown = className(p.unknown_class);
    s.string("unknown_class", &unknown, {"low", "medium", "high"});
    p.unknown_class = unknown == "low" ? kLow : (unknown == "medium" ? kMedium : kHigh);
    std::string unaware = className(p.unaware_class);
    s.string("unaware_class", &unaware, {"low", "medium", "high"});
    p.unaware_class = unaware == "low" ? kLow : (unaware == "medium" ? kMedium : kHigh);
    s.number("unknown_cost", &p.unknown_cost, 0.0, 100.0);
    s.number("unknown_fill", &p.unknown_fill, 0.0, 100.0);
    s.number("weight", &p.weight, 0.0, 1e4);
    s.number("exponent", &p.exponent, 0.1, 10.0);
    s.rejectUnknown();
  }
  {
    YamlReader s = r.sub("global");
    GlobalConfig& p = c.global;
    s.positive("step", &p.step, 10.0);
    s.positive("bin_size", &p.bin_size, 10.0);
    s.integer("headings", &p.headings, 8, 720);
    s.integer("steering_samples", &p.steering_samples, 1, 21);
    s.positive("min_turning_radius", &p.min_turning_radius, 100.0);
    s.number("clearance", &p.clearance, 0.0, 10.0);
    s.positive("goal_tolerance", &p.goal_tolerance, 50.0);
    s.number("steering_penalty", &p.steering_penalty, 0.0, 10.0);
    s.number("steering_change_penalty", &p.steering_change_penalty, 0.0, 10.0);
    s.number("heuristic_weight", &p.heuristic_weight, 1.0, 10.0);
    s.integer("max_expansions", &p.max_expansions, 100, 100000000);
    s.boolean("slope_obstacles", &p.slope_obstacles);
    s.number("replace_ratio", &p.replace_ratio, 0.1, 1.0);
    s.rejectUnknown();
  }
  {
    YamlReader s = r.sub("teb");
    TebConfig& p = c.teb;
    s.positive("horizon", &p.horizon, 100.0);
    s.positive("spacing", &p.spacing, 5.0);
    s.positive("max_speed", &p.max_speed, 100.0);
    s.positive("creep_speed", &p.creep_speed, 100.0);
    s.positive("min_dt", &p.min_dt, 1.0);
    s.positive("min_turning_radius", &p.min_turning_radius, 100.0);
    s.number("clearance", &p.clearance, 0.0, 10.0);
    s.integer("iterations", &p.iterations, 1, 1000);
    s.number("mobility_blur", &p.mobility_blur, 0.0, 10.0);
    s.number("mobility_depth", &p.mobility_depth, 0.0, 100.0);
    s.number("mobility_depth_cap", &p.mobility_depth_cap, 0.0, 100.0);
    s.positive("feasibility_horizon", &p.feasibility_horizon, 100.0);
    s.number("low_stop_horizon", &p.low_stop_horizon, 0.0, 100.0);
    s.number("unexplored_speed", &p.unexplored_speed, 0.0, 100.0);
    s.number("unexplored_horizon", &p.unexplored_horizon, 0.0, 100.0);
    s.number("tolerance", &p.tolerance, 0.0, 1.0);
    for (auto [key, v] : std::initializer_list<std::pair<const char*, double*>>{
             {"weight_path", &p.weight_path},           {"weight_path_along", &p.weight_path_along},
             {"weight_obstacle", &p.weight_obstacle},   {"weight_mobility", &p.weight_mobility},
             {"weight_infeasible", &p.weight_infeasible}, {"weight_kinematics", &p.weight_kinematics},
             {"weight_turning", &p.weight_turning},     {"weight_forward", &p.weight_forward},
             {"weight_speed", &p.weight_speed},         {"weight_acceleration", &p.weight_acceleration},
             {"weight_time", &p.weight_time}})
      s.number(key, v, 0.0, 1e6);
    s.rejectUnknown();
  }
  {
    YamlReader s = r.sub("tilt");
    TiltConfig& p = c.tilt;
    s.integer("passes", &p.passes, 1, 36);
    s.positive("step_deg", &p.step_deg, 45.0);
    s.integer("threads", &p.threads, 0, 64);
    s.number("slope_tolerance_deg", &p.slope_tolerance_deg, 0.0, 45.0);
    s.positive("slope_lookahead", &p.slope_lookahead, 100.0);
    s.number("min_accel", &p.min_accel, 0.0, 10.0);
    s.rejectUnknown();
  }
  {  // recovery/: config/driver.yaml (its other keys are the collection driver's)
    YamlReader s = sharedFile(r, "recovery");
    s.number("stuck_min_command", &rc.stuck_min_command, 0.0, 10.0);
    s.number("stuck_max_speed", &rc.stuck_max_speed, 0.0, 10.0);
    s.positive("stuck_time", &rc.stuck_time, 600.0);
    s.positive("tooth_period", &rc.tooth_period, 60.0);
    s.integer("teeth_per_direction", &rc.teeth_per_direction, 1, 100);
    s.number("recovery_accelerator", &rc.recovery_accelerator, 0.0, 1.0);
    s.number("free_speed", &rc.free_speed, 0.0, 10.0);
    s.positive("free_time", &rc.free_time, 600.0);
    s.positive("recovery_timeout", &rc.recovery_timeout, 3600.0);
  }
  r.rejectUnknown();
  const std::string why = c.validate();
  if (!why.empty()) throw ConfigError(why);
  *config = c;
  *recovery = rc;
}

}  // namespace ssma_planner
