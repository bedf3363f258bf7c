// Reads the planner's configuration: config/planner.yaml (cost/, global/, teb/, tilt/), the
// vehicle from config/vehicle.yaml (under vehicle/), the ground of each mobility class from
// config/terrain.yaml's terrain_types and the stuck recovery from config/driver.yaml (under
// recovery/); planner_node's launch loads all four into its private namespace. Every key is
// validated; a misspelt one is an error naming it.
#pragma once

#include <yaml-cpp/yaml.h>

#include <set>
#include <string>
#include <vector>

#include "ssma_config/yaml_reader.h"
#include "ssma_planner/planner_config.h"
#include "ssma_planner/recovery.h"

namespace ssma_planner {

using ConfigError = ssma_config::ConfigError;
using ConfigOverride = ssma_config::ConfigOverride;

/// The ground of each class from a terrain_types list (config/terrain.yaml): per class, the
/// mean over its types of the middle of each range. A class without types keeps `fallback`'s.
std::array<GroundParams, 3> groundFromTerrainTypes(const YAML::Node& types, const std::array<GroundParams, 3>& fallback);

/// PlannerConfig and RecoveryConfig from `root` (the keys above); top-level keys in
/// `other_keys` belong to the caller and are skipped. Throws ConfigError naming the first bad
/// key, or the inconsistency PlannerConfig::validate() finds. `overrides` receives the keys of
/// planner.yaml's sections whose values differ from the defaults (not vehicle/, terrain_types
/// or recovery/, whose files have their own defaults).
void loadPlannerConfig(const YAML::Node& root, PlannerConfig* config, RecoveryConfig* recovery,
                       const std::set<std::string>& other_keys = {}, std::vector<ConfigOverride>* overrides = nullptr);

}  // namespace ssma_planner
