// SSMA's one YAML configuration reader. Each C++ package reads its config/*.yaml (or its
// node's private parameters, converted by xmlRpcToYaml) into its core Config structs with
// it: one key at a time, each with its range, the struct's field holding the default.
#pragma once

#include <yaml-cpp/yaml.h>

#include <array>
#include <cstdint>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace ssma_config {

/// A malformed or out-of-range parameter; what() starts with the key's full name.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A key whose value replaced a different default (values as text).
struct ConfigOverride {
  std::string key;  //!< full name, e.g. "world/hill_amplitude"
  std::string default_value;
  std::string value;
};

/// Reads the keys of one YAML map into fields, each with its range; an absent key keeps the
/// field's value (the default). Remembers the keys it was asked for so that a misspelt key
/// is reported instead of silently ignored, and, given `overrides`, lists every key whose
/// value differs from the default it replaces (tests compare the shipped YAML with the
/// structs' defaults that way).
class YamlReader {
 public:
  /// `prefix` is the full name of `node` ("" at the top), used in messages. A null or
  /// absent node reads as an empty map.
  YamlReader(const YAML::Node& node, std::string prefix, std::vector<ConfigOverride>* overrides = nullptr);

  /// A number in [lo, hi].
  void number(const std::string& key, double* v, double lo, double hi);
  /// A number in (0, hi].
  void positive(const std::string& key, double* v, double hi = 1e9) { number(key, v, 1e-9, hi); }
  /// An integer in [lo, hi].
  void integer(const std::string& key, int* v, int lo, int hi);
  /// A non-negative integer below 2^53 (a seed).
  void seed(const std::string& key, uint64_t* v);
  /// true or false.
  void boolean(const std::string& key, bool* v);
  /// A string, one of `allowed` when that is not empty.
  void string(const std::string& key, std::string* v, const std::set<std::string>& allowed = {});
  /// Like string(), and an error when the result is empty.
  void nonEmptyString(const std::string& key, std::string* v);
  /// A list of exactly three numbers, each in [lo, hi]; `what` replaces the message's
  /// description of the expected value when given (e.g. "[r, g, b] in [0, 1]").
  void triple(const std::string& key, std::array<double, 3>* v, double lo, double hi, const std::string& what = "");
  /// A required [min, max] pair with lo <= min <= max <= hi.
  void range(const std::string& key, double* min, double* max, double lo, double hi);

  /// The reader of the sub-map at `key` (marked as known), with this reader's overrides.
  YamlReader sub(const std::string& key);
  /// The sub-node at `key` (may be null), marked as known.
  YAML::Node child(const std::string& key);
  /// Marks `key` as known without reading it (read by someone else).
  void allow(const std::string& key) { known_.insert(key); }
  /// Throws ConfigError for the first key nobody asked for.
  void rejectUnknown() const;
  /// Full name of `key`.
  std::string name(const std::string& key) const { return prefix_.empty() ? key : prefix_ + "/" + key; }

  /// "%g" of a number, as the messages print them.
  static std::string format(double v);

 private:
  bool has(const std::string& key) const;
  std::string text(const std::string& key) const;
  void note(const std::string& key, const std::string& from, const std::string& to);
  YAML::Node node_;
  std::string prefix_;
  std::vector<ConfigOverride>* overrides_;
  std::set<std::string> known_;
};

/// The YAML document in `path`; ConfigError "<path>: <why>" when it is missing or malformed.
YAML::Node loadYamlFile(const std::string& path);

}  // namespace ssma_config
