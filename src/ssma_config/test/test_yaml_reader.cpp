#include <gtest/gtest.h>

#include <functional>

#include "ssma_config/yaml_reader.h"

using ssma_config::ConfigError;
using ssma_config::ConfigOverride;
using ssma_config::YamlReader;

namespace {

std::string errorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(YamlReader, ReadsValuesAndKeepsTheDefaultsOfAbsentKeys) {
  const YAML::Node n = YAML::Load("{a: 2.5, i: 7, flag: true, name: mud, sub: {x: 3}}");
  YamlReader r(n, "top");
  double a = 1.0, absent = 4.0;
  int i = 0;
  bool flag = false;
  std::string name = "asphalt";
  r.number("a", &a, 0.0, 10.0);
  r.number("absent", &absent, 0.0, 10.0);
  r.integer("i", &i, 0, 10);
  r.boolean("flag", &flag);
  r.string("name", &name, {"asphalt", "mud"});
  YamlReader s = r.sub("sub");
  double x = 0.0;
  s.number("x", &x, 0.0, 10.0);
  s.rejectUnknown();
  r.rejectUnknown();
  EXPECT_DOUBLE_EQ(a, 2.5);
  EXPECT_DOUBLE_EQ(absent, 4.0);
  EXPECT_EQ(i, 7);
  EXPECT_TRUE(flag);
  EXPECT_EQ(name, "mud");
  EXPECT_DOUBLE_EQ(x, 3.0);
}

TEST(YamlReader, ErrorsNameTheKey) {
  const YAML::Node n = YAML::Load("{a: heavy, b: 20, i: 2.5, s: [1], t: [1, 2], r: [3, 1], k: wet, sub: {typo: 1}}");
  YamlReader r(n, "vehicle");
  double v = 0.0;
  int i = 0;
  std::string s;
  std::array<double, 3> t{};
  double lo = 0, hi = 0;
  EXPECT_EQ(errorOf([&] { r.number("a", &v, 0, 10); }), "vehicle/a: expected a number, got 'heavy'");
  EXPECT_EQ(errorOf([&] { r.number("b", &v, 0, 10); }), "vehicle/b: 20 is outside [0, 10]");
  EXPECT_EQ(errorOf([&] { r.integer("i", &i, 0, 10); }), "vehicle/i: expected an integer, got '2.5'");
  EXPECT_EQ(errorOf([&] { r.string("s", &s); }), "vehicle/s: expected a string");
  EXPECT_EQ(errorOf([&] { r.string("k", &s, {"dry", "icy"}); }), "vehicle/k: 'wet' is not one of dry, icy");
  EXPECT_EQ(errorOf([&] { r.triple("t", &t, 0, 1, "[r, g, b] in [0, 1]"); }), "vehicle/t: expected [r, g, b] in [0, 1]");
  EXPECT_EQ(errorOf([&] { r.range("r", &lo, &hi, 0, 10); }), "vehicle/r: [3, 1] must satisfy 0 <= min <= max <= 10");
  EXPECT_EQ(errorOf([&] { r.range("missing", &lo, &hi, 0, 10); }), "vehicle/missing: missing (expected [min, max])");
  EXPECT_EQ(errorOf([&] { r.nonEmptyString("missing_name", &s); }), "vehicle/missing_name: must not be empty");
  EXPECT_EQ(errorOf([&] { r.sub("sub").rejectUnknown(); }), "vehicle/sub/typo: unknown parameter");
  EXPECT_EQ(errorOf([&] { YamlReader(YAML::Load("[1, 2]"), "world"); }), "world: expected a map of parameters");
  YamlReader top(YAML::Load("{seed: 3, extra: 1}"), "");
  uint64_t seed = 0;
  top.seed("seed", &seed);
  EXPECT_EQ(seed, 3u);
  EXPECT_EQ(errorOf([&] { top.rejectUnknown(); }), "extra: unknown parameter");
  top.allow("extra");
  EXPECT_EQ(errorOf([&] { top.rejectUnknown(); }), "");
}

TEST(YamlReader, ListsTheKeysThatOverrideADefault) {
  const YAML::Node n = YAML::Load("{same: 1.0, other: 2.0, flag: false, name: b, sub: {x: 5, y: 0}, t: [0, 0, 1]}");
  std::vector<ConfigOverride> overrides;
  YamlReader r(n, "", &overrides);
  double same = 1.0, other = 1.0;
  bool flag = true;
  std::string name = "a";
  std::array<double, 3> t{0, 0, 1};
  r.number("same", &same, 0, 10);
  r.number("other", &other, 0, 10);
  r.boolean("flag", &flag);
  r.string("name", &name);
  r.triple("t", &t, 0, 1);
  YamlReader s = r.sub("sub");
  int x = 5, y = 1;
  s.integer("x", &x, 0, 10);
  s.integer("y", &y, 0, 10);
  ASSERT_EQ(overrides.size(), 4u);
  EXPECT_EQ(overrides[0].key, "other");
  EXPECT_EQ(overrides[0].default_value, "1");
  EXPECT_EQ(overrides[0].value, "2");
  EXPECT_EQ(overrides[1].key, "flag");
  EXPECT_EQ(overrides[2].key, "name");
  EXPECT_EQ(overrides[2].value, "'b'");
  EXPECT_EQ(overrides[3].key, "sub/y");
}

TEST(YamlReader, ANullNodeReadsAsAnEmptyMap) {
  YamlReader r(YAML::Node(), "map");
  double v = 1.5;
  r.number("a", &v, 0, 10);
  EXPECT_DOUBLE_EQ(v, 1.5);
  EXPECT_NO_THROW(r.rejectUnknown());
  YamlReader s = r.sub("fusion");
  EXPECT_EQ(s.name("x"), "map/fusion/x");
}

TEST(LoadYamlFile, NamesTheFileItCannotRead) {
  try {
    ssma_config::loadYamlFile("/nonexistent/ssma.yaml");
    FAIL() << "no error";
  } catch (const ssma_config::ConfigError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("/nonexistent/ssma.yaml: ", 0), 0u) << e.what();
  }
}
