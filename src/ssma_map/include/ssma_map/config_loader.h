// Reads the map's configuration from YAML (config/map.yaml, or the node's private
// parameters converted to YAML) into MapConfig, validating every key.
#pragma once

#include <yaml-cpp/yaml.h>

#include <set>
#include <string>
#include <vector>

#include "ssma_config/yaml_reader.h"
#include "ssma_map/map_config.h"

namespace ssma_map {

/// A malformed or out-of-range parameter; what() starts with the key's full name.
using ConfigError = ssma_config::ConfigError;
/// A key whose YAML value replaced a different default.
using ConfigOverride = ssma_config::ConfigOverride;
/// The workspace's one YAML reader (ranges, key names in errors, unknown keys rejected).
using YamlReader = ssma_config::YamlReader;

/// Overrides MapConfig's defaults with `root`, laid out as config/map.yaml (resolution,
/// occupancy/, fusion/, footprint/, grid/). Top-level keys in `other_keys` belong to the
/// caller (the node's own parameters) and are skipped; any other unknown key is an error.
/// Throws ConfigError naming the first bad key. `overrides`, when given, receives every key
/// whose value differs from MapConfig's default.
MapConfig loadMapConfig(const YAML::Node& root, const std::set<std::string>& other_keys = {},
                        std::vector<ConfigOverride>* overrides = nullptr);

/// The same from a YAML file.
MapConfig loadMapConfigFile(const std::string& path, const std::set<std::string>& other_keys = {},
                            std::vector<ConfigOverride>* overrides = nullptr);

}  // namespace ssma_map
