#include <gtest/gtest.h>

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

TEST(Config, EmptyTreeGivesTheStructDefaults) {
  YAML::Node root = projectYaml();
  root.remove("vehicle");
  const SimulatorConfig c = loadSimulatorConfig(root);
  EXPECT_DOUBLE_EQ(c.vehicle.mass, VehicleConfig{}.mass);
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
