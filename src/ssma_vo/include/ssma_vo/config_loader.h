// Reads the visual odometry's configuration from YAML (config/vo.yaml, or vo_node's private
// parameters converted to YAML) into VoConfig, validating every key.
#pragma once

#include <yaml-cpp/yaml.h>

#include <set>
#include <string>
#include <vector>

#include "ssma_config/yaml_reader.h"
#include "ssma_vo/visual_odometry.h"

namespace ssma_vo {

/// A malformed or out-of-range parameter; what() starts with the key's full name.
using ConfigError = ssma_config::ConfigError;
/// A key whose YAML value replaced a different default.
using ConfigOverride = ssma_config::ConfigOverride;
/// The workspace's one YAML reader (ranges, key names in errors, unknown keys rejected).
using YamlReader = ssma_config::YamlReader;

/// Overrides VoConfig's defaults with `root`, a flat map whose keys are VoConfig's field
/// names (config/vo.yaml); `scale_source` is one of ground, wheel, both, none.
/// `base_to_camera` is not a key: vo_node takes it from TF, vo_run from its flags.
/// Top-level keys in `other_keys` belong to the caller (the node's own parameters) and are
/// skipped; any other unknown key is an error. The result has passed VoConfig::validate().
/// Throws ConfigError naming the first bad key. `overrides`, when given, receives every key
/// whose value differs from VoConfig's default.
VoConfig loadVoConfig(const YAML::Node& root, const std::set<std::string>& other_keys = {},
                      std::vector<ConfigOverride>* overrides = nullptr);

/// The same from a YAML file; ConfigError names the file when it cannot be parsed.
VoConfig loadVoConfigFile(const std::string& path, const std::set<std::string>& other_keys = {},
                          std::vector<ConfigOverride>* overrides = nullptr);

}  // namespace ssma_vo
