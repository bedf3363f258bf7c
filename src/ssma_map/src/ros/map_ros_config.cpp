#include "map_ros_config.h"

#include "ssma_map/config_loader.h"

namespace ssma_map {

const std::set<std::string>& nodeConfigKeys() {
  static const std::set<std::string> keys = {
      "map_frame",       "publish_rate",  "tf_timeout",     "sensor_frame", "map_path", "load_path",  "resume",
      "autosave_period", "max_stamp_age", "max_stamp_lead", "visual",       "markers",  "acknowledge", "ordered"};
  return keys;
}

NodeConfig loadNodeConfig(const YAML::Node& root, std::vector<ConfigOverride>* overrides) {
  NodeConfig c;
  YamlReader top(root, "", overrides);
  top.nonEmptyString("map_frame", &c.map_frame);
  top.number("publish_rate", &c.publish_rate, 0.01, 100.0);
  top.number("tf_timeout", &c.tf_timeout, 0.0, 10.0);
  top.string("sensor_frame", &c.sensor_frame);
  top.string("map_path", &c.map_path);
  top.string("load_path", &c.load_path);
  top.boolean("resume", &c.resume);
  top.number("autosave_period", &c.autosave_period, 0.0, 1e6);
  top.number("max_stamp_age", &c.max_stamp_age, 1e-3, 1e6);
  top.number("max_stamp_lead", &c.max_stamp_lead, 1e-3, 1e6);
  top.boolean("acknowledge", &c.acknowledge);
  top.boolean("ordered", &c.ordered);
  const YAML::Node visual = root.IsMap() ? root["visual"] : YAML::Node();
  YamlReader v = top.sub("visual");
  if (visual.IsDefined() && !visual.IsNull()) {
    for (const char* key : {"resolution", "x_min", "y_min", "ground_z"})
      if (!visual.IsMap() || !visual[key].IsDefined())
        throw ConfigError(v.name(key) + ": missing (visual/ gives the whole BEV geometry or none of it)");
    c.visual_given = true;
  }
  v.number("resolution", &c.visual_resolution, 1e-3, 10.0);
  v.number("x_min", &c.visual_x_min, -1000.0, 1000.0);
  v.number("y_min", &c.visual_y_min, -1000.0, 1000.0);
  v.number("ground_z", &c.visual_ground_z, -100.0, 100.0);
  v.rejectUnknown();
  YamlReader m = top.sub("markers");
  m.boolean("enabled", &c.markers);
  m.integer("max_voxels", &c.max_marker_voxels, 0, 10000000);
  m.rejectUnknown();
  // The remaining top-level keys are the core's; loadMapConfig checks those.
  return c;
}

}  // namespace ssma_map
