// config/planner.yaml against PlannerConfig's and PlannerNodeConfig's defaults; the vehicle,
// terrain, map and driver files the launch loads beside it against the defaults the core
// assumes without them; malformed values named by key.
#include <gtest/gtest.h>

#include "planner_node_config.h"
#include "ssma_config/yaml_reader.h"
#include "ssma_planner/config_loader.h"

using namespace ssma_planner;

namespace {
const std::string kDir = SSMA_CONFIG_DIR;

YAML::Node file(const std::string& name) { return ssma_config::loadYamlFile(kDir + "/" + name); }

/// planner.yaml with the three files navigate.launch loads beside it.
YAML::Node launched() {
  YAML::Node root = file("planner.yaml");
  root["vehicle"] = file("vehicle.yaml");
  root["terrain_types"] = file("terrain.yaml")["terrain_types"];
  root["recovery"] = file("driver.yaml");
  return root;
}
}  // namespace

TEST(PlannerConfigFile, PlannerYamlIsTheDefaults) {
  std::vector<ConfigOverride> overrides;
  PlannerConfig c;
  RecoveryConfig r;
  loadPlannerConfig(file("planner.yaml"), &c, &r, plannerNodeKeys(), &overrides);
  for (const auto& o : overrides) ADD_FAILURE() << o.key << ": " << o.value << " in the file, " << o.default_value << " in the code";
  std::vector<ConfigOverride> node_overrides;
  YAML::Node root = file("planner.yaml");
  for (const char* k : {"cost", "global", "teb", "tilt"}) root.remove(k);
  loadPlannerNodeConfig(root, &node_overrides);
  for (const auto& o : node_overrides) ADD_FAILURE() << o.key << ": " << o.value << " in the file, " << o.default_value << " in the code";
}

TEST(PlannerConfigFile, TheFilesBesideItAgreeWithTheCoreDefaults) {
  PlannerConfig c;
  RecoveryConfig r;
  loadPlannerConfig(launched(), &c, &r, plannerNodeKeys());
  const PlannerConfig d;
  EXPECT_DOUBLE_EQ(c.vehicle.mass, d.vehicle.mass);
  EXPECT_DOUBLE_EQ(c.vehicle.wheelbase, d.vehicle.wheelbase);
  EXPECT_DOUBLE_EQ(c.vehicle.motor_max_torque, d.vehicle.motor_max_torque);
  EXPECT_DOUBLE_EQ(c.vehicle.max_steering_angle, d.vehicle.max_steering_angle);
  EXPECT_DOUBLE_EQ(c.vehicle.length, d.vehicle.length);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(c.cost.ground[k].friction, d.cost.ground[k].friction, 1e-3) << className(k);
    EXPECT_NEAR(c.cost.ground[k].rolling_resistance, d.cost.ground[k].rolling_resistance, 1e-3) << className(k);
  }
  const RecoveryConfig rd;
  EXPECT_DOUBLE_EQ(r.stuck_time, rd.stuck_time);
  EXPECT_DOUBLE_EQ(r.recovery_timeout, rd.recovery_timeout);
  EXPECT_EQ(r.teeth_per_direction, rd.teeth_per_direction);
  // The costmap's class costs are map_node's.
  const YAML::Node cost = file("map.yaml")["grid"]["cost"];
  for (int k = 0; k < 3; ++k) EXPECT_DOUBLE_EQ(c.cost.class_cost[k], cost[k].as<double>());
  // The planner's lattice is the world's.
  const YAML::Node world = file("world.yaml");
  const PlannerNodeConfig n = loadPlannerNodeConfig([] {
    YAML::Node root = file("planner.yaml");
    for (const char* k : {"cost", "global", "teb", "tilt"}) root.remove(k);
    return root;
  }());
  EXPECT_DOUBLE_EQ(n.size_x, world["size_x"].as<double>());
  EXPECT_DOUBLE_EQ(n.size_y, world["size_y"].as<double>());
  EXPECT_DOUBLE_EQ(n.resolution, world["resolution"].as<double>());
}

TEST(PlannerConfigFile, MalformedValuesAreNamed) {
  auto error = [](YAML::Node root) {
    try {
      PlannerConfig c;
      RecoveryConfig r;
      loadPlannerConfig(root, &c, &r, plannerNodeKeys());
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  YAML::Node a = launched();
  a["teb"]["max_speed"] = "fast";
  EXPECT_EQ(error(a).rfind("teb/max_speed", 0), 0u) << error(a);
  YAML::Node b = launched();
  b["global"]["min_turning_radius"] = 1.0;
  EXPECT_NE(error(b).find("global/min_turning_radius"), std::string::npos) << error(b);
  YAML::Node c = launched();
  c["tilt"]["pases"] = 9;
  EXPECT_NE(error(c).find("tilt/pases"), std::string::npos) << error(c);
  YAML::Node d = launched();
  d["terrain_types"][0]["friction"] = "slippery";
  EXPECT_NE(error(d).find("terrain_types[0]/friction"), std::string::npos) << error(d);
  YAML::Node e = file("planner.yaml");
  e["costs"] = "magic";
  for (const char* k : {"cost", "global", "teb", "tilt"}) e.remove(k);
  try {
    loadPlannerNodeConfig(e);
    ADD_FAILURE() << "costs: magic accepted";
  } catch (const ConfigError& err) {
    EXPECT_EQ(std::string(err.what()).rfind("costs", 0), 0u) << err.what();
  }
}

TEST(StuckRecovery, RocksTheVehicleAsTheDriverDoesThenGivesUp) {
  RecoveryConfig c;
  StuckRecovery r(c);
  RawCommand raw;
  double t = 0;
  // Commanded 1 m/s, not moving: stuck after 1.5 s.
  for (; t < 1.45; t += 0.1) EXPECT_EQ(r.update(t, 1.0, 0.0, &raw), StuckRecovery::State::kDriving);
  for (; t < 1.65; t += 0.1) r.update(t, 1.0, 0.0, &raw);
  EXPECT_EQ(r.state(), StuckRecovery::State::kRecovering);
  EXPECT_EQ(raw.direction, 1);
  // Reverse after three teeth.
  for (; t < 5.0; t += 0.1) r.update(t, 1.0, 0.0, &raw);
  EXPECT_EQ(raw.direction, -1);
  // Freed: moving for a second ends it.
  for (double t2 = t; t2 < t + 1.2; t2 += 0.1) r.update(t2, 1.0, 0.5, &raw);
  EXPECT_EQ(r.state(), StuckRecovery::State::kDriving);
  EXPECT_EQ(r.recoveries(), 1);
  // Stuck again for good: gives up after recovery_timeout.
  StuckRecovery s(c);
  for (t = 0; t < 20; t += 0.1) s.update(t, 1.0, 0.0, &raw);
  EXPECT_EQ(s.state(), StuckRecovery::State::kGaveUp);
  EXPECT_EQ(s.giveUps(), 1);
}
