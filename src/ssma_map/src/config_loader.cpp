#include "ssma_map/config_loader.h"

#include <cmath>
#include <cstdio>

#include "ssma_map/mobility_octree.h"

namespace ssma_map {

namespace {
std::string fmt(double v) { return YamlReader::format(v); }
}  // namespace

MapConfig loadMapConfig(const YAML::Node& root, const std::set<std::string>& other_keys,
                        std::vector<ConfigOverride>* overrides) {
  MapConfig c;
  YamlReader top(root, "", overrides);
  for (const auto& k : other_keys) top.allow(k);
  top.number("resolution", &c.resolution, 0.01, 2.0);

  YamlReader o = top.sub("occupancy");
  OccupancyConfig& oc = c.occupancy;
  o.number("prob_hit", &oc.prob_hit, 0.5001, 0.9999);
  o.number("prob_miss", &oc.prob_miss, 0.0001, 0.4999);
  o.number("clamp_min", &oc.clamp_min, 0.0001, 0.4999);
  o.number("clamp_max", &oc.clamp_max, 0.5001, 0.9999);
  o.number("max_range", &oc.max_range, -1.0, 1000.0);
  o.boolean("mark_unknown_free", &oc.mark_unknown_free);
  o.rejectUnknown();

  YamlReader f = top.sub("fusion");
  FusionConfig& fc = c.fusion;
  f.triple("class_prior", &fc.class_prior, 1e-3, 1.0);
  if (std::fabs(fc.class_prior[0] + fc.class_prior[1] + fc.class_prior[2] - 1.0) > 1e-3)
    throw ConfigError("fusion/class_prior: must sum to 1");
  f.number("prob_floor", &fc.prob_floor, 1e-6, 0.3);
  f.number("proprio_weight", &fc.proprio_weight, 0.0, 100.0);
  f.number("visual_weight", &fc.visual_weight, 0.0, 100.0);
  f.number("class_clamp", &fc.class_clamp, 0.1, kMaxEvidenceDeficit);
  f.number("visual_clamp", &fc.visual_clamp, 0.0, kMaxEvidenceDeficit);
  f.number("visual_on_proprio_scale", &fc.visual_on_proprio_scale, 0.0, 1.0);
  f.number("visual_max_range", &fc.visual_max_range, -1.0, 1000.0);
  f.number("surface_search", &fc.surface_search, 0.0, 5.0);
  f.boolean("proprio_marks_ground", &fc.proprio_marks_ground);
  f.integer("prune_tolerance", &fc.prune_tolerance, 0, 32);
  f.rejectUnknown();

  YamlReader fp = top.sub("footprint");
  FootprintConfig& fpc = c.footprint;
  fp.number("length", &fpc.length, 0.01, 20.0);
  fp.number("width", &fpc.width, 0.01, 20.0);
  fp.number("offset_x", &fpc.offset_x, -10.0, 10.0);
  fp.number("base_height", &fpc.base_height, -5.0, 5.0);
  fp.rejectUnknown();

  YamlReader g = top.sub("grid");
  GridConfig& gc = c.grid;
  g.number("resolution", &gc.resolution, 0.01, 10.0);
  g.number("anchor_x", &gc.anchor_x, -1e6, 1e6);
  g.number("anchor_y", &gc.anchor_y, -1e6, 1e6);
  std::array<double, 3> cost{static_cast<double>(gc.cost[0]), static_cast<double>(gc.cost[1]),
                             static_cast<double>(gc.cost[2])};
  g.triple("cost", &cost, 0.0, 100.0);
  for (int i = 0; i < 3; ++i) {
    if (cost[i] != std::floor(cost[i])) throw ConfigError("grid/cost: expected integers in [0, 100]");
    gc.cost[i] = static_cast<int>(cost[i]);
  }
  g.boolean("expected_cost", &gc.expected_cost);
  g.rejectUnknown();
  if (gc.resolution < c.resolution - 1e-9)
    throw ConfigError("grid/resolution: " + fmt(gc.resolution) + " is finer than the tree's resolution " +
                      fmt(c.resolution));

  top.rejectUnknown();
  return c;
}

MapConfig loadMapConfigFile(const std::string& path, const std::set<std::string>& other_keys,
                            std::vector<ConfigOverride>* overrides) {
  return loadMapConfig(ssma_config::loadYamlFile(path), other_keys, overrides);
}

}  // namespace ssma_map
