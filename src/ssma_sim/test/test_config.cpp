#include <gtest/gtest.h>

#include <map>

#include "sim_test_utils.h"

using namespace ssma_sim;

namespace {

YAML::Node projectYaml() {
  const std::string dir = SSMA_CONFIG_DIR;
  YAML::Node root = YAML::LoadFile(dir + "/sim.yaml");
  root["world"] = YAML::LoadFile(dir + "/world.yaml");
  root["vehicle"] = YAML::LoadFile(dir + "/vehicle.yaml");
  root["sensors"] = YAML::LoadFile(dir + "/sensors.yaml");
  root["terrain_types"] = YAML::LoadFile(dir + "/terrain.yaml")["terrain_types"];
  return root;
}

std::string errorOf(const YAML::Node& root) {
  try {
    loadSimulatorConfig(root);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Config, ProjectFilesLoadWithTheirValues) {
  const SimulatorConfig c = test::projectConfig();
  EXPECT_DOUBLE_EQ(c.vehicle.length, 1.30);
  EXPECT_DOUBLE_EQ(c.vehicle.width, 0.77);
  EXPECT_DOUBLE_EQ(c.vehicle.height, 1.00);
  EXPECT_DOUBLE_EQ(c.sensors.imu.rate, 100.0);
  EXPECT_EQ(c.terrain_types.size(), 6u);
  EXPECT_EQ(c.terrain_types[0].name, "mud");
  EXPECT_DOUBLE_EQ(c.terrain_types[0].friction.max, 0.20);
  EXPECT_GE(c.sensors.camera.width, 320);
  EXPECT_GE(c.sensors.camera.height, 240);
}

TEST(Config, AKeyOverridesItsDefaultAndAMissingKeyKeepsIt) {
  YAML::Node root = projectYaml();
  const double other = VehicleConfig{}.mass + 17.0;
  root["vehicle"]["mass"] = other;
  std::vector<ConfigOverride> overrides;
  EXPECT_DOUBLE_EQ(loadSimulatorConfig(root, &overrides).vehicle.mass, other);
  ASSERT_FALSE(overrides.empty());
  bool listed = false;
  for (const ConfigOverride& o : overrides) listed |= o.key == "vehicle/mass";
  EXPECT_TRUE(listed);
  root.remove("vehicle");
  overrides.clear();
  EXPECT_DOUBLE_EQ(loadSimulatorConfig(root, &overrides).vehicle.mass, VehicleConfig{}.mass);
  for (const ConfigOverride& o : overrides) EXPECT_NE(o.key.rfind("vehicle/", 0), 0u) << o.key;
}

// The shipped YAML files (config/) hold the defaults of the core's Config structs: a key
// whose value differs must be listed here with the reason, or the defaults are changed.
TEST(Config, ShippedYamlAgreesWithTheStructDefaults) {
  const std::map<std::string, std::string> reasons = {};  // key -> why the YAML differs
  std::vector<ConfigOverride> overrides;
  loadSimulatorConfigDir(SSMA_CONFIG_DIR, &overrides);
  for (const ConfigOverride& o : overrides)
    EXPECT_TRUE(reasons.count(o.key)) << o.key << ": the YAML says " << o.value << ", the default is "
                                      << o.default_value << " (change the default, or give the reason here)";
}

TEST(Config, MalformedNumberNamesTheKey) {
  YAML::Node root = projectYaml();
  root["vehicle"]["mass"] = "heavy";
  EXPECT_EQ(errorOf(root).rfind("vehicle/mass: expected a number", 0), 0u) << errorOf(root);
}

TEST(Config, OutOfRangeNamesTheKey) {
  YAML::Node root = projectYaml();
  root["sensors"]["imu"]["rate"] = -5.0;
  EXPECT_EQ(errorOf(root).rfind("sensors/imu/rate:", 0), 0u) << errorOf(root);
  root = projectYaml();
  root["sensors"]["camera"]["rate"] = 1000.0;  // faster than physics
  EXPECT_EQ(errorOf(root).rfind("sensors/camera/rate:", 0), 0u) << errorOf(root);
}

TEST(Config, UnknownKeyIsRejected) {
  YAML::Node root = projectYaml();
  root["vehicle"]["wheel_radious"] = 0.2;
  EXPECT_EQ(errorOf(root), "vehicle/wheel_radious: unknown parameter");
}

TEST(Config, TerrainRangeMustBeOrdered) {
  YAML::Node root = projectYaml();
  root["terrain_types"][2]["friction"][0] = 0.9;
  root["terrain_types"][2]["friction"][1] = 0.3;
  EXPECT_EQ(errorOf(root).rfind("terrain_types[2]/friction:", 0), 0u) << errorOf(root);
  root = projectYaml();
  root["terrain_types"][1]["mobility"] = "fast";
  EXPECT_EQ(errorOf(root).rfind("terrain_types[1]/mobility:", 0), 0u) << errorOf(root);
}

TEST(Config, SingleTypeMustExist) {
  SimulatorConfig c = test::projectConfig();
  c.world.single_type = "lava";
  EXPECT_THROW(TerrainGenerator(c.world, c.terrain_types).generate(), std::invalid_argument);
}
