// Reads the map's configuration from YAML (config/map.yaml, or the node's private
// parameters converted to YAML) into MapConfig, validating every key.
#pragma once

#include <yaml-cpp/yaml.h>

#include <array>
#include <set>
#include <stdexcept>
#include <string>

#include "ssma_map/map_config.h"

namespace ssma_map {

/// A malformed or out-of-range parameter; what() starts with the key's full name.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Reads the keys of one YAML map into fields, each with its range; remembers the keys it
/// was asked for so that a misspelt key is reported instead of silently ignored.
class YamlReader {
 public:
  /// `prefix` is the full name of `node` ("" at the top), used in messages.
  YamlReader(const YAML::Node& node, std::string prefix);
  /// A number in [lo, hi]; absent keys keep *v.
  void number(const std::string& key, double* v, double lo, double hi);
  /// An integer in [lo, hi].
  void integer(const std::string& key, int* v, int lo, int hi);
  /// true or false.
  void boolean(const std::string& key, bool* v);
  /// A string (non-empty when `required_non_empty`).
  void string(const std::string& key, std::string* v, bool required_non_empty = false);
  /// A list of exactly three numbers, each in [lo, hi].
  void triple(const std::string& key, std::array<double, 3>* v, double lo, double hi);
  /// The sub-map at `key` (may be null), marked as known.
  YAML::Node child(const std::string& key);
  /// Marks `key` as known without reading it (read by someone else).
  void allow(const std::string& key) { known_.insert(key); }
  /// Throws ConfigError for the first key nobody asked for.
  void rejectUnknown() const;
  /// Full name of `key`.
  std::string name(const std::string& key) const { return prefix_.empty() ? key : prefix_ + "/" + key; }

 private:
  std::string text(const std::string& key) const;
  YAML::Node node_;
  std::string prefix_;
  std::set<std::string> known_;
};

/// Overrides MapConfig's defaults with `root`, laid out as config/map.yaml (resolution,
/// occupancy/, fusion/, footprint/, grid/). Top-level keys in `other_keys` belong to the
/// caller (the node's own parameters) and are skipped; any other unknown key is an error.
/// Throws ConfigError naming the first bad key.
MapConfig loadMapConfig(const YAML::Node& root, const std::set<std::string>& other_keys = {});

/// The same from a YAML file.
MapConfig loadMapConfigFile(const std::string& path, const std::set<std::string>& other_keys = {});

}  // namespace ssma_map
