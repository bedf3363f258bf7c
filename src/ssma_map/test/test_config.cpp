// config/map.yaml and the validation of map parameters.
#include <gtest/gtest.h>

#include <map>

#include "map_ros_config.h"
#include "ssma_map/config_loader.h"

using namespace ssma_map;

namespace {
std::string errorOf(const std::string& yaml, const std::set<std::string>& other = {}) {
  try {
    loadMapConfig(YAML::Load(yaml), other);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(MapConfig, RepositoryFileLoads) {
  MapConfig c;
  ASSERT_NO_THROW(c = loadMapConfigFile(std::string(SSMA_CONFIG_DIR) + "/map.yaml", nodeConfigKeys()));
  EXPECT_DOUBLE_EQ(c.resolution, 0.1);
  EXPECT_GT(c.fusion.proprio_weight, c.fusion.visual_weight);
  EXPECT_GE(c.grid.resolution, c.resolution);
}

TEST(MapConfig, AKeyOverridesItsDefaultAndAMissingKeyKeepsIt) {
  const MapConfig d;
  std::vector<ConfigOverride> overrides;
  const MapConfig c = loadMapConfig(YAML::Load("{fusion: {visual_weight: 0.123}}"), {}, &overrides);
  EXPECT_EQ(c.fusion.visual_weight, 0.123);
  ASSERT_NE(d.fusion.visual_weight, 0.123);
  ASSERT_EQ(overrides.size(), 1u);
  EXPECT_EQ(overrides[0].key, "fusion/visual_weight");
  const MapConfig e = loadMapConfig(YAML::Load("{}"));
  EXPECT_EQ(e.resolution, d.resolution);
  EXPECT_EQ(e.fusion.visual_weight, d.fusion.visual_weight);
  EXPECT_EQ(e.grid.cost, d.grid.cost);
}

// config/map.yaml holds MapConfig's and map_node's defaults: a key whose value differs must be
// listed here with the reason, or the default is changed.
TEST(MapConfig, ShippedYamlAgreesWithTheStructDefaults) {
  const std::map<std::string, std::string> reasons = {};  // key -> why the YAML differs
  const YAML::Node root = YAML::LoadFile(std::string(SSMA_CONFIG_DIR) + "/map.yaml");
  std::vector<ConfigOverride> overrides;
  loadMapConfig(root, nodeConfigKeys(), &overrides);
  loadNodeConfig(root, &overrides);
  for (const ConfigOverride& o : overrides)
    EXPECT_TRUE(reasons.count(o.key)) << o.key << ": the YAML says " << o.value << ", the default is "
                                      << o.default_value << " (change the default, or give the reason here)";
}

TEST(MapConfig, BadKeysAreNamedInFull) {
  EXPECT_EQ(errorOf("fusion: {visual_weigth: 0.2}"), "fusion/visual_weigth: unknown parameter");
  EXPECT_EQ(errorOf("occupancy: {prob_hit: 0.3}"), "occupancy/prob_hit: 0.3 is outside [0.5001, 0.9999]");
  EXPECT_EQ(errorOf("grid: {cost: [90, 40]}"), "grid/cost: expected a list of three numbers in [0, 100]");
  EXPECT_EQ(errorOf("fusion: {class_prior: [0.5, 0.5, 0.5]}"), "fusion/class_prior: must sum to 1");
  EXPECT_EQ(errorOf("footprint: {length: abc}"), "footprint/length: expected a number, got 'abc'");
  EXPECT_EQ(errorOf("grid: {resolution: 0.05}"), "grid/resolution: 0.05 is finer than the tree's resolution 0.1");
  EXPECT_EQ(errorOf("map_frame: map"), "map_frame: unknown parameter");
  EXPECT_EQ(errorOf("map_frame: map", {"map_frame"}), "");
  EXPECT_EQ(errorOf("fusion: 3"), "fusion: expected a map of parameters");
}

// The BEV's geometry comes on mobility/visual_geometry; visual/ (for bags without it) gives
// all of it or none.
TEST(NodeConfig, VisualGeometryIsAllOrNothing) {
  EXPECT_FALSE(loadNodeConfig(YAML::Load("{}")).visual_given);
  EXPECT_FALSE(loadNodeConfig(YAML::LoadFile(std::string(SSMA_CONFIG_DIR) + "/map.yaml")).visual_given);
  const NodeConfig c =
      loadNodeConfig(YAML::Load("{visual: {resolution: 0.05, x_min: 2.65, y_min: -3.2, ground_z: -0.17}}"));
  EXPECT_TRUE(c.visual_given);
  EXPECT_EQ(c.visual_resolution, 0.05);
  EXPECT_EQ(c.visual_x_min, 2.65);
  EXPECT_EQ(c.visual_y_min, -3.2);
  EXPECT_EQ(c.visual_ground_z, -0.17);
  std::string error;
  try {
    loadNodeConfig(YAML::Load("{visual: {resolution: 0.05, x_min: 2.0, y_min: -2.0}}"));
  } catch (const ConfigError& e) {
    error = e.what();
  }
  EXPECT_EQ(error, "visual/ground_z: missing (visual/ gives the whole BEV geometry or none of it)");
}

// The footprint is the simulated vehicle's (config/vehicle.yaml, the one description of it):
// base_link is at axle height, wheel_radius above the ground.
TEST(MapConfig, FootprintDefaultsAreTheVehicles) {
  const YAML::Node vehicle = YAML::LoadFile(std::string(SSMA_CONFIG_DIR) + "/vehicle.yaml");
  const FootprintConfig f;
  EXPECT_EQ(f.length, vehicle["length"].as<double>());
  EXPECT_EQ(f.width, vehicle["width"].as<double>());
  EXPECT_EQ(f.base_height, vehicle["wheel_radius"].as<double>());
  EXPECT_EQ(f.offset_x, 0.0);
}
