#include "vo_node_config.h"

namespace ssma_vo {

using ssma_config::ConfigError;
using ssma_config::YamlReader;

const std::set<std::string>& voNodeConfigKeys() {
  static const std::set<std::string> keys = {
      "odom_frame",  "base_frame",      "camera_frame",      "publish_tf",   "initial_pose", "initial_pose_tolerance",
      "base_height", "points_rate",     "trajectory_file",   "trajectory_period", "wheel_max_age"};
  return keys;
}

std::string toString(InitialPose pose) { return pose == InitialPose::kGroundTruth ? "ground_truth" : "identity"; }

VoNodeConfig loadVoNodeConfig(const YAML::Node& root, std::vector<ssma_config::ConfigOverride>* overrides) {
  VoNodeConfig c;
  YamlReader r(root, "", overrides);
  r.nonEmptyString("odom_frame", &c.odom_frame);
  r.nonEmptyString("base_frame", &c.base_frame);
  r.string("camera_frame", &c.camera_frame);
  if (c.odom_frame == c.base_frame) throw ConfigError(r.name("base_frame") + ": must differ from odom_frame");
  r.boolean("publish_tf", &c.publish_tf);
  std::string start = toString(c.initial_pose);
  r.string("initial_pose", &start, {"identity", "ground_truth"});
  c.initial_pose = start == "ground_truth" ? InitialPose::kGroundTruth : InitialPose::kIdentity;
  r.positive("initial_pose_tolerance", &c.initial_pose_tolerance, 10.0);
  r.number("base_height", &c.base_height, -5.0, 5.0);
  r.number("points_rate", &c.points_rate, 0.0, 100.0);
  r.string("trajectory_file", &c.trajectory_file);
  r.number("trajectory_period", &c.trajectory_period, 0.1, 3600.0);
  r.positive("wheel_max_age", &c.wheel_max_age, 10.0);
  c.camera_height_given = root.IsMap() && root["camera_height"].IsDefined() && !root["camera_height"].IsNull();
  return c;
}

}  // namespace ssma_vo
