#include "ssma_config/yaml_reader.h"

#include <cmath>
#include <cstdio>

namespace ssma_config {

YamlReader::YamlReader(const YAML::Node& node, std::string prefix, std::vector<ConfigOverride>* overrides)
    : node_(node), prefix_(std::move(prefix)), overrides_(overrides) {
  if (node_ && !node_.IsNull() && !node_.IsMap()) throw ConfigError(prefix_ + ": expected a map of parameters");
}

std::string YamlReader::format(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%g", v);
  return buf;
}

bool YamlReader::has(const std::string& key) const { return node_ && node_.IsMap() && node_[key]; }

std::string YamlReader::text(const std::string& key) const {
  const YAML::Node n = node_[key];
  return n.IsScalar() ? n.Scalar() : "<" + std::string(n.IsSequence() ? "list" : "map") + ">";
}

void YamlReader::note(const std::string& key, const std::string& from, const std::string& to) {
  if (overrides_) overrides_->push_back({name(key), from, to});
}

void YamlReader::number(const std::string& key, double* v, double lo, double hi) {
  known_.insert(key);
  if (!has(key)) return;
  double x;
  try {
    x = node_[key].as<double>();
  } catch (const YAML::Exception&) {
    throw ConfigError(name(key) + ": expected a number, got '" + text(key) + "'");
  }
  if (!std::isfinite(x) || x < lo || x > hi)
    throw ConfigError(name(key) + ": " + text(key) + " is outside [" + format(lo) + ", " + format(hi) + "]");
  if (x != *v) note(key, format(*v), format(x));
  *v = x;
}

void YamlReader::integer(const std::string& key, int* v, int lo, int hi) {
  double d = *v;
  number(key, &d, lo, hi);
  if (d != std::floor(d)) throw ConfigError(name(key) + ": expected an integer, got '" + text(key) + "'");
  *v = static_cast<int>(d);
}

void YamlReader::seed(const std::string& key, uint64_t* v) {
  double d = static_cast<double>(*v);
  number(key, &d, 0, 9.0e15);
  if (d != std::floor(d)) throw ConfigError(name(key) + ": expected a non-negative integer");
  *v = static_cast<uint64_t>(d);
}

void YamlReader::boolean(const std::string& key, bool* v) {
  known_.insert(key);
  if (!has(key)) return;
  bool b;
  try {
    b = node_[key].as<bool>();
  } catch (const YAML::Exception&) {
    throw ConfigError(name(key) + ": expected true or false, got '" + text(key) + "'");
  }
  if (b != *v) note(key, *v ? "true" : "false", b ? "true" : "false");
  *v = b;
}

void YamlReader::string(const std::string& key, std::string* v, const std::set<std::string>& allowed) {
  known_.insert(key);
  if (!has(key)) return;
  if (!node_[key].IsScalar()) throw ConfigError(name(key) + ": expected a string");
  const std::string s = node_[key].as<std::string>();
  if (!allowed.empty() && !allowed.count(s)) {
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
    throw ConfigError(name(key) + ": '" + s + "' is not one of " + list);
  }
  if (s != *v) note(key, "'" + *v + "'", "'" + s + "'");
  *v = s;
}

void YamlReader::nonEmptyString(const std::string& key, std::string* v) {
  string(key, v);
  if (v->empty()) throw ConfigError(name(key) + ": must not be empty");
}

void YamlReader::triple(const std::string& key, std::array<double, 3>* v, double lo, double hi,
                        const std::string& what) {
  known_.insert(key);
  if (!has(key)) return;
  const YAML::Node n = node_[key];
  const std::string error = name(key) + ": expected " +
                            (what.empty() ? "a list of three numbers in [" + format(lo) + ", " + format(hi) + "]" : what);
  if (!n.IsSequence() || n.size() != 3) throw ConfigError(error);
  std::array<double, 3> x;
  for (int i = 0; i < 3; ++i) {
    try {
      x[i] = n[i].as<double>();
    } catch (const YAML::Exception&) {
      throw ConfigError(error);
    }
    if (!std::isfinite(x[i]) || x[i] < lo || x[i] > hi) throw ConfigError(error);
  }
  if (x != *v)
    note(key, "[" + format((*v)[0]) + ", " + format((*v)[1]) + ", " + format((*v)[2]) + "]",
         "[" + format(x[0]) + ", " + format(x[1]) + ", " + format(x[2]) + "]");
  *v = x;
}

void YamlReader::range(const std::string& key, double* min, double* max, double lo, double hi) {
  known_.insert(key);
  if (!has(key)) throw ConfigError(name(key) + ": missing (expected [min, max])");
  const YAML::Node n = node_[key];
  if (!n.IsSequence() || n.size() != 2) throw ConfigError(name(key) + ": expected [min, max]");
  double a, b;
  try {
    a = n[0].as<double>();
    b = n[1].as<double>();
  } catch (const YAML::Exception&) {
    throw ConfigError(name(key) + ": expected two numbers");
  }
  if (!(a <= b) || a < lo || b > hi)
    throw ConfigError(name(key) + ": [" + format(a) + ", " + format(b) + "] must satisfy " + format(lo) +
                      " <= min <= max <= " + format(hi));
  *min = a, *max = b;
}

YamlReader YamlReader::sub(const std::string& key) { return YamlReader(child(key), name(key), overrides_); }

YAML::Node YamlReader::child(const std::string& key) {
  known_.insert(key);
  return node_ && node_.IsMap() ? node_[key] : YAML::Node();
}

void YamlReader::rejectUnknown() const {
  if (!node_ || !node_.IsMap()) return;
  for (const auto& kv : node_) {
    const std::string k = kv.first.as<std::string>();
    if (!known_.count(k)) throw ConfigError(name(k) + ": unknown parameter");
  }
}

YAML::Node loadYamlFile(const std::string& path) {
  try {
    return YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    throw ConfigError(path + ": " + e.what());
  }
}

}  // namespace ssma_config
