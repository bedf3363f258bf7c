// config/map.yaml and the validation of map parameters.
#include <gtest/gtest.h>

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
  // map_node's own keys (src/ros/map_ros_config.cpp nodeConfigKeys; the core does not link the node).
  const std::set<std::string> node_keys = {
      "map_frame",       "publish_rate", "tf_timeout",    "sensor_frame",   "map_path", "load_path",  "resume",
      "autosave_period", "visual",       "max_stamp_age", "max_stamp_lead", "markers",  "acknowledge"};
  MapConfig c;
  ASSERT_NO_THROW(c = loadMapConfigFile(std::string(SSMA_CONFIG_DIR) + "/map.yaml", node_keys));
  EXPECT_DOUBLE_EQ(c.resolution, 0.1);
  EXPECT_GT(c.fusion.proprio_weight, c.fusion.visual_weight);
  EXPECT_GE(c.grid.resolution, c.resolution);
}

TEST(MapConfig, EmptyYamlGivesTheDefaults) {
  const MapConfig c = loadMapConfig(YAML::Load("{}"));
  const MapConfig d;
  EXPECT_EQ(c.resolution, d.resolution);
  EXPECT_EQ(c.fusion.visual_weight, d.fusion.visual_weight);
  EXPECT_EQ(c.grid.cost, d.grid.cost);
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
