#include "ssma_sim/config_loader.h"

#include <array>
#include <set>

namespace ssma_sim {

namespace {

using ssma_config::YamlReader;

/// An [r, g, b] colour in [0, 1]; an absent key keeps *c.
void color(YamlReader& r, const std::string& key, Eigen::Vector3f* c) {
  std::array<double, 3> v{(*c)[0], (*c)[1], (*c)[2]};
  r.triple(key, &v, 0.0, 1.0, "[r, g, b] in [0, 1]");
  *c = Eigen::Vector3f(static_cast<float>(v[0]), static_cast<float>(v[1]), static_cast<float>(v[2]));
}

int patternId(const std::string& s) {
  static const char* names[] = {"asphalt", "grass", "gravel", "sand", "mud", "snow"};
  for (int i = 0; i < 6; ++i)
    if (s == names[i]) return i;
  return -1;
}

std::vector<TerrainType> readTerrainTypes(const YAML::Node& list) {
  if (!list || !list.IsSequence() || list.size() == 0)
    throw ConfigError("terrain_types: expected a non-empty list of terrain types");
  std::vector<TerrainType> types;
  std::set<std::string> names;
  for (size_t i = 0; i < list.size(); ++i) {
    const std::string prefix = "terrain_types[" + std::to_string(i) + "]";
    YamlReader r(list[i], prefix);
    TerrainType t;
    r.string("name", &t.name);
    if (t.name.empty()) throw ConfigError(prefix + "/name: missing");
    if (!names.insert(t.name).second) throw ConfigError(prefix + "/name: '" + t.name + "' appears twice");
    std::string mobility;
    r.string("mobility", &mobility, {"low", "medium", "high"});
    if (mobility.empty()) throw ConfigError(prefix + "/mobility: missing (low, medium or high)");
    t.mobility = mobility == "low" ? Mobility::Low : (mobility == "medium" ? Mobility::Medium : Mobility::High);
    r.range("friction", &t.friction.min, &t.friction.max, 0.01, 2.0);
    r.range("roughness_granularity", &t.roughness_granularity.min, &t.roughness_granularity.max, 1e-4, 2.0);
    r.range("roughness_amplitude", &t.roughness_amplitude.min, &t.roughness_amplitude.max, 0.0, 0.5);
    r.range("sinkage", &t.sinkage.min, &t.sinkage.max, 0.0, 0.3);
    r.range("rolling_resistance", &t.rolling_resistance.min, &t.rolling_resistance.max, 0.0, 1.0);
    YamlReader look = r.sub("look");
    std::string pattern = "asphalt";
    look.string("pattern", &pattern, {"asphalt", "grass", "gravel", "sand", "mud", "snow"});
    t.look.pattern = patternId(pattern);
    color(look, "base_color", &t.look.base_color);
    color(look, "secondary_color", &t.look.secondary_color);
    look.positive("pattern_scale", &t.look.pattern_scale, 100.0);
    look.rejectUnknown();
    r.rejectUnknown();
    types.push_back(t);
  }
  return types;
}

}  // namespace

SimulatorConfig loadSimulatorConfig(const YAML::Node& root, std::vector<ConfigOverride>* overrides) {
  SimulatorConfig c;
  YamlReader top(root, "", overrides);
  SimConfig& s = c.sim;
  top.positive("physics_rate", &s.physics_rate, 5000.0);
  top.positive("clock_rate", &s.clock_rate, 5000.0);
  top.number("real_time_factor", &s.real_time_factor, 0.0, 1000.0);
  top.boolean("publish_ground_truth_tf", &s.publish_ground_truth_tf);
  top.number("stop_after", &s.stop_after, 0.0, 1e7);
  top.number("lockstep", &s.lockstep, 0.0, 10.0);
  top.positive("lockstep_timeout", &s.lockstep_timeout, 3600.0);
  top.positive("lockstep_start_timeout", &s.lockstep_start_timeout, 600.0);
  top.string("spawn", &s.spawn, {"origin", "random"});

  YamlReader w(top.child("world"), "world", overrides);
  WorldConfig& wc = c.world;
  w.seed("seed", &wc.seed);
  w.positive("size_x", &wc.size_x, 2000.0);
  w.positive("size_y", &wc.size_y, 2000.0);
  w.number("resolution", &wc.resolution, 0.05, 2.0);
  w.number("hill_amplitude", &wc.hill_amplitude, 0.0, 50.0);
  w.positive("hill_wavelength", &wc.hill_wavelength, 1000.0);
  w.integer("steep_mounds", &wc.steep_mounds, 0, 1000);
  w.number("mound_height", &wc.mound_height, 0.0, 50.0);
  w.number("mound_slope_deg", &wc.mound_slope_deg, 1.0, 80.0);
  w.integer("patches", &wc.patches, 1, 10000);
  w.number("patch_warp", &wc.patch_warp, 0.0, 100.0);
  w.number("flat_spawn_radius", &wc.flat_spawn_radius, 0.0, 100.0);
  w.integer("trees", &wc.trees, 0, 100000);
  w.integer("rocks", &wc.rocks, 0, 100000);
  w.string("single_type", &wc.single_type);
  w.rejectUnknown();
  if (wc.size_x / wc.resolution > 8000 || wc.size_y / wc.resolution > 8000)
    throw ConfigError("world/resolution: the grid would exceed 8000 samples a side");

  c.terrain_types = readTerrainTypes(top.child("terrain_types"));

  YamlReader v(top.child("vehicle"), "vehicle", overrides);
  VehicleConfig& vc = c.vehicle;
  v.positive("length", &vc.length, 10.0);
  v.positive("width", &vc.width, 10.0);
  v.positive("height", &vc.height, 10.0);
  v.positive("mass", &vc.mass, 1e5);
  v.positive("body_height", &vc.body_height, 5.0);
  v.positive("ground_clearance", &vc.ground_clearance, 2.0);
  v.positive("wheelbase", &vc.wheelbase, 10.0);
  v.positive("track", &vc.track, 10.0);
  v.positive("wheel_radius", &vc.wheel_radius, 2.0);
  v.positive("wheel_width", &vc.wheel_width, 2.0);
  v.positive("wheel_inertia", &vc.wheel_inertia, 100.0);
  v.positive("suspension_stiffness", &vc.suspension_stiffness, 1e7);
  v.number("suspension_damping", &vc.suspension_damping, 0.0, 1e6);
  v.positive("suspension_travel", &vc.suspension_travel, 1.0);
  v.positive("motor_max_torque", &vc.motor_max_torque, 1e4);
  v.positive("motor_base_speed", &vc.motor_base_speed, 1e5);
  v.positive("motor_max_speed", &vc.motor_max_speed, 1e5);
  v.positive("gear_ratio", &vc.gear_ratio, 1000.0);
  v.number("driveline_efficiency", &vc.driveline_efficiency, 0.05, 1.0);
  v.positive("motor_torque_constant", &vc.motor_torque_constant, 100.0);
  v.number("motor_no_load_current", &vc.motor_no_load_current, 0.0, 1000.0);
  v.number("motor_resistance", &vc.motor_resistance, 0.0, 100.0);
  v.positive("battery_voltage", &vc.battery_voltage, 2000.0);
  v.number("battery_resistance", &vc.battery_resistance, 0.0, 100.0);
  v.number("brake_max_torque", &vc.brake_max_torque, 0.0, 1e5);
  v.number("max_steering_angle", &vc.max_steering_angle, 0.01, 1.2);
  v.positive("steering_rate", &vc.steering_rate, 100.0);
  v.positive("max_speed", &vc.max_speed, 100.0);
  v.number("speed_kp", &vc.speed_kp, 0.0, 100.0);
  v.positive("speed_ki", &vc.speed_ki, 100.0);
  v.positive("tire_longitudinal_stiffness", &vc.tire_longitudinal_stiffness, 1000.0);
  v.positive("tire_lateral_stiffness", &vc.tire_lateral_stiffness, 1000.0);
  v.positive("tire_contact_length", &vc.tire_contact_length, 2.0);
  v.positive("command_timeout", &vc.command_timeout, 60.0);
  v.rejectUnknown();
  if (vc.motor_base_speed >= vc.motor_max_speed)
    throw ConfigError("vehicle/motor_base_speed: must be below vehicle/motor_max_speed");
  if (vc.mass * 9.81 / (4 * vc.suspension_stiffness) > 0.9 * vc.suspension_travel)
    throw ConfigError("vehicle/suspension_stiffness: too soft, the vehicle would rest on its bump stops");

  YamlReader sen(top.child("sensors"), "sensors", overrides);
  SensorConfig& sc = c.sensors;
  sen.positive("state_rate", &sc.state_rate, 5000.0);
  sen.positive("odom_rate", &sc.odom_rate, 5000.0);
  YamlReader imu(sen.child("imu"), "sensors/imu", overrides);
  imu.positive("rate", &sc.imu.rate, 5000.0);
  imu.number("accel_noise", &sc.imu.accel_noise, 0.0, 100.0);
  imu.number("gyro_noise", &sc.imu.gyro_noise, 0.0, 100.0);
  imu.number("accel_bias", &sc.imu.accel_bias, 0.0, 100.0);
  imu.number("gyro_bias", &sc.imu.gyro_bias, 0.0, 100.0);
  imu.number("accel_bias_walk", &sc.imu.accel_bias_walk, 0.0, 100.0);
  imu.number("gyro_bias_walk", &sc.imu.gyro_bias_walk, 0.0, 100.0);
  imu.number("mount_x", &sc.imu.mount_x, -5.0, 5.0);
  imu.number("mount_y", &sc.imu.mount_y, -5.0, 5.0);
  imu.number("mount_z", &sc.imu.mount_z, -5.0, 5.0);
  imu.rejectUnknown();
  YamlReader gps(sen.child("gps"), "sensors/gps", overrides);
  gps.positive("rate", &sc.gps.rate, 1000.0);
  gps.number("noise", &sc.gps.noise, 0.0, 1000.0);
  gps.number("latitude", &sc.gps.latitude, -89.0, 89.0);
  gps.number("longitude", &sc.gps.longitude, -180.0, 180.0);
  gps.number("altitude", &sc.gps.altitude, -1000.0, 10000.0);
  gps.rejectUnknown();
  YamlReader cam(sen.child("camera"), "sensors/camera", overrides);
  CameraConfig& cc = sc.camera;
  cam.boolean("enabled", &cc.enabled);
  cam.integer("width", &cc.width, 16, 4096);
  cam.integer("height", &cc.height, 16, 4096);
  cam.number("horizontal_fov_deg", &cc.horizontal_fov_deg, 10.0, 170.0);
  cam.positive("rate", &cc.rate, 1000.0);
  cam.number("mount_x", &cc.mount_x, -5.0, 5.0);
  cam.number("mount_y", &cc.mount_y, -5.0, 5.0);
  cam.number("mount_z", &cc.mount_z, -5.0, 5.0);
  cam.number("view_start_ahead_of_bumper", &cc.view_start_ahead_of_bumper, 0.0, 100.0);
  cam.positive("near_clip", &cc.near_clip, 10.0);
  cam.positive("far_clip", &cc.far_clip, 10000.0);
  cam.rejectUnknown();
  sen.rejectUnknown();
  for (const auto& [key, rate] : {std::pair<const char*, double>{"sensors/imu/rate", sc.imu.rate},
                                  {"sensors/state_rate", sc.state_rate},
                                  {"sensors/camera/rate", cc.rate},
                                  {"clock_rate", s.clock_rate}}) {
    if (rate > s.physics_rate) throw ConfigError(std::string(key) + ": must not exceed physics_rate");
  }
  return c;
}

SimulatorConfig loadSimulatorConfigDir(const std::string& dir, std::vector<ConfigOverride>* overrides) {
  auto load = [&](const std::string& file) { return ssma_config::loadYamlFile(dir + "/" + file); };
  YAML::Node root = load("sim.yaml");
  root["world"] = load("world.yaml");
  root["vehicle"] = load("vehicle.yaml");
  root["sensors"] = load("sensors.yaml");
  root["terrain_types"] = load("terrain.yaml")["terrain_types"];
  return loadSimulatorConfig(root, overrides);
}

}  // namespace ssma_sim
