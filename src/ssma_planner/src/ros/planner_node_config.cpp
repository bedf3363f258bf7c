#include "planner_node_config.h"

#include <cmath>

namespace ssma_planner {

using ssma_config::ConfigError;
using ssma_config::YamlReader;

std::string toString(CostSource s) {
  switch (s) {
    case CostSource::kCostmap: return "costmap";
    case CostSource::kGroundTruth: return "ground_truth";
    default: return "none";
  }
}

GridGeometry PlannerNodeConfig::geometry() const {
  GridGeometry g;
  g.resolution = resolution;
  const int half_x = static_cast<int>(std::lround(0.5 * size_x / resolution));
  const int half_y = static_cast<int>(std::lround(0.5 * size_y / resolution));
  g.width = 2 * half_x + 1;
  g.height = 2 * half_y + 1;
  g.origin_x = center_x - (half_x + 0.5) * resolution;
  g.origin_y = center_y - (half_y + 0.5) * resolution;
  return g;
}

const std::set<std::string>& plannerNodeKeys() {
  static const std::set<std::string> keys = {
      "map_frame", "odom_topic", "control_rate", "costs", "obstacles", "goal_tolerance", "replan_period",
      "blocked_lookahead", "max_path_deviation", "costmap_timeout", "goal_timeout", "unreachable_timeout", "publish_passes", "backoff_distance", "backoff_speed", "backoff_turns", "keep_marks", "keep_marks_clear", "slope_mark_length", "slope_mark_width", "heights_dir", "goal_settle", "idle_hold", "idle_hold_from", "costmap_sync", "costmap_sync_timeout", "grid"};
  return keys;
}

PlannerNodeConfig loadPlannerNodeConfig(const YAML::Node& root, std::vector<ssma_config::ConfigOverride>* overrides) {
  PlannerNodeConfig c;
  YamlReader r(root, "", overrides);
  r.nonEmptyString("map_frame", &c.map_frame);
  r.nonEmptyString("odom_topic", &c.odom_topic);
  r.number("control_rate", &c.control_rate, 1.0, 100.0);
  std::string costs = toString(c.costs);
  r.string("costs", &costs, {"costmap", "ground_truth", "none"});
  c.costs = costs == "costmap" ? CostSource::kCostmap : (costs == "ground_truth" ? CostSource::kGroundTruth : CostSource::kNone);
  r.string("obstacles", &c.obstacles, {"ground_truth"});
  r.positive("goal_tolerance", &c.goal_tolerance, 50.0);
  r.positive("replan_period", &c.replan_period, 600.0);
  r.positive("blocked_lookahead", &c.blocked_lookahead, 100.0);
  r.positive("max_path_deviation", &c.max_path_deviation, 100.0);
  r.positive("costmap_timeout", &c.costmap_timeout, 3600.0);
  r.positive("goal_timeout", &c.goal_timeout, 1e6);
  r.positive("unreachable_timeout", &c.unreachable_timeout, 3600.0);
  r.boolean("publish_passes", &c.publish_passes);
  r.number("backoff_distance", &c.backoff_distance, 0.0, 20.0);
  r.positive("backoff_speed", &c.backoff_speed, 3.0);
  r.boolean("backoff_turns", &c.backoff_turns);
  r.boolean("keep_marks", &c.keep_marks);
  r.number("keep_marks_clear", &c.keep_marks_clear, 0.0, 100.0);
  r.positive("slope_mark_length", &c.slope_mark_length, 50.0);
  r.positive("slope_mark_width", &c.slope_mark_width, 50.0);
  r.string("heights_dir", &c.heights_dir);
  r.number("goal_settle", &c.goal_settle, 0.0, 60.0);
  r.number("idle_hold", &c.idle_hold, 0.0, 3600.0);
  r.number("idle_hold_from", &c.idle_hold_from, 0.0, 3600.0);
  r.number("costmap_sync", &c.costmap_sync, 0.0, 60.0);
  r.positive("costmap_sync_timeout", &c.costmap_sync_timeout, 3600.0);
  YamlReader g = r.sub("grid");
  g.positive("resolution", &c.resolution, 10.0);
  g.positive("size_x", &c.size_x, 1e5);
  g.positive("size_y", &c.size_y, 1e5);
  g.number("center_x", &c.center_x, -1e6, 1e6);
  g.number("center_y", &c.center_y, -1e6, 1e6);
  g.rejectUnknown();
  if (c.geometry().size() > 100000000u) throw ConfigError("grid: more than 10^8 cells");
  return c;
}

}  // namespace ssma_planner
