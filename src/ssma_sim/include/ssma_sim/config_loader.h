// Reads the simulator's configuration from YAML (the files in config/, or the node's
// parameters converted to YAML) into the core Config structs, validating each key with
// the workspace's one reader (ssma_config::YamlReader).
#pragma once

#include <yaml-cpp/yaml.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "ssma_config/yaml_reader.h"
#include "ssma_sim/simulator.h"

namespace ssma_sim {

/// A malformed or out-of-range parameter; what() starts with the key's full name.
using ConfigError = ssma_config::ConfigError;
/// A key whose YAML value replaced a different default.
using ConfigOverride = ssma_config::ConfigOverride;

/// Overrides the defaults of SimulatorConfig with `root`, laid out as the sim node's
/// private namespace: sim keys at the top, `world/`, `vehicle/`, `sensors/` and the
/// `terrain_types` list. Throws ConfigError naming the first bad key. `overrides`, when
/// given, receives every key whose value differs from its default (the terrain types have
/// no defaults and are not listed).
SimulatorConfig loadSimulatorConfig(const YAML::Node& root, std::vector<ConfigOverride>* overrides = nullptr);

/// The same from the files of a config directory (terrain.yaml, world.yaml, vehicle.yaml,
/// sensors.yaml, sim.yaml), merged as launch/sim.launch merges them.
SimulatorConfig loadSimulatorConfigDir(const std::string& config_dir, std::vector<ConfigOverride>* overrides = nullptr);

}  // namespace ssma_sim
