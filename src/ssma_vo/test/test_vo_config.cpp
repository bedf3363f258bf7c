// config/vo.yaml and the validation of the visual odometry's and vo_node's parameters.
#include <gtest/gtest.h>

#include <map>

#include "ssma_vo/config_loader.h"
#include "vo_node_config.h"

using namespace ssma_vo;

namespace {

std::string errorOf(const std::string& yaml, const std::set<std::string>& other = {}) {
  try {
    loadVoConfig(YAML::Load(yaml), other);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

std::string nodeErrorOf(const std::string& yaml) {
  try {
    loadVoNodeConfig(YAML::Load(yaml));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

std::string path(const std::string& file) { return std::string(SSMA_CONFIG_DIR) + "/" + file; }

}  // namespace

TEST(VoConfig, RepositoryFileLoads) {
  VoConfig c;
  ASSERT_NO_THROW(c = loadVoConfigFile(path("vo.yaml"), voNodeConfigKeys()));
  EXPECT_EQ(c.scale_source, ScaleSource::kGround);
  EXPECT_EQ(c.window, 7);
  EXPECT_TRUE(c.base_to_camera.isApprox(Eigen::Isometry3d::Identity()));
}

// config/vo.yaml holds VoConfig's and vo_node's defaults: a key whose value differs must be
// listed here with the reason, or the default is changed.
TEST(VoConfig, ShippedYamlAgreesWithTheStructDefaults) {
  const std::map<std::string, std::string> reasons = {};  // key -> why the YAML differs
  const YAML::Node root = YAML::LoadFile(path("vo.yaml"));
  std::vector<ConfigOverride> overrides;
  loadVoConfig(root, voNodeConfigKeys(), &overrides);
  const VoNodeConfig node = loadVoNodeConfig(root, &overrides);
  for (const ConfigOverride& o : overrides)
    EXPECT_TRUE(reasons.count(o.key)) << o.key << ": the YAML says " << o.value << ", the default is "
                                      << o.default_value << " (change the default, or give the reason here)";
  // vo_node's camera height comes from TF unless the file says otherwise.
  EXPECT_FALSE(node.camera_height_given);
}

// Every field of VoConfig but base_to_camera is a key: each of these values replaces its
// default, and only that one.
TEST(VoConfig, EveryFieldIsAKey) {
  const std::vector<std::pair<std::string, std::string>> values = {
      {"camera_height", "1.2"}, {"scale_source", "both"}, {"equalize", "false"}, {"max_features", "300"},
      {"min_feature_distance", "9"}, {"corner_quality", "0.01"}, {"klt_window", "21"}, {"klt_levels", "4"},
      {"klt_max_fb_error", "0.5"}, {"ransac_px", "2"}, {"min_inliers", "30"}, {"init_parallax_px", "20"},
      {"init_min_points", "60"}, {"min_triangulation_deg", "2"}, {"still_px", "0.5"}, {"init_wheel_ratio", "2"}, {"wheel_max_speed", "4"},
      {"keyframe_parallax_px", "20"},
      {"keyframe_tracked_ratio", "0.5"}, {"keyframe_max_interval", "2"}, {"window", "9"}, {"ba_iterations", "5"},
      {"huber_px", "2"}, {"ground_max_depth", "12"}, {"ground_max_tilt_deg", "10"}, {"ground_inlier", "0.05"},
      {"ground_min_points", "20"}, {"ground_min_parallax_deg", "2"}, {"ground_filter_frames", "5"}, {"ground_max_step", "0.1"},
      {"ground_residuals", "true"}, {"ground_sigma", "0.1"}, {"wheel_sigma", "0.1"}, {"min_frame_mean", "10"},
      {"max_frame_mean", "240"}, {"min_corners", "20"}, {"blur_ratio", "0.3"}, {"dropped_gap", "2.5"}};
  EXPECT_EQ(values.size(), 38u);  // VoConfig's fields less base_to_camera
  for (const auto& [key, value] : values) {
    std::vector<ConfigOverride> overrides;
    ASSERT_NO_THROW(loadVoConfig(YAML::Load("{" + key + ": " + value + "}"), {}, &overrides)) << key;
    ASSERT_EQ(overrides.size(), 1u) << key;
    EXPECT_EQ(overrides[0].key, key);
  }
  const VoConfig c = loadVoConfig(YAML::Load("{camera_height: 1.2, scale_source: wheel, window: 9, blur_ratio: 0.3}"));
  EXPECT_EQ(c.camera_height, 1.2);
  EXPECT_EQ(c.scale_source, ScaleSource::kWheel);
  EXPECT_EQ(c.window, 9);
  EXPECT_EQ(c.blur_ratio, 0.3);
}

TEST(VoConfig, BadKeysAreNamedInFull) {
  EXPECT_EQ(errorOf("window: -3"), "window: -3 is outside [2, 50]");
  EXPECT_EQ(errorOf("window: 2.5"), "window: expected an integer, got '2.5'");
  EXPECT_EQ(errorOf("klt_window: 16"), "klt_window: 16 is not odd");
  EXPECT_EQ(errorOf("scale_source: gps"), "scale_source: 'gps' is not one of both, ground, none, wheel");
  EXPECT_EQ(errorOf("ransac_px: abc"), "ransac_px: expected a number, got 'abc'");
  EXPECT_EQ(errorOf("ransac_px: 0"), "ransac_px: 0 is outside [1e-09, 20]");
  EXPECT_EQ(errorOf("min_inliers: 300"), "min_inliers: 300 must be below max_features (250)");
  EXPECT_EQ(errorOf("still_px: 15"), "still_px: 15 must be below init_parallax_px (12)");
  EXPECT_EQ(errorOf("{min_frame_mean: 100, max_frame_mean: 90}"), "max_frame_mean: 90 is not above min_frame_mean 100");
  EXPECT_EQ(errorOf("windw: 3"), "windw: unknown parameter");
  EXPECT_EQ(errorOf("base_to_camera: [0, 0, 1]"), "base_to_camera: unknown parameter");
  EXPECT_EQ(errorOf("publish_tf: true"), "publish_tf: unknown parameter");
  EXPECT_EQ(errorOf("publish_tf: true", voNodeConfigKeys()), "");
  EXPECT_EQ(errorOf("[1, 2]"), ": expected a map of parameters");
}

TEST(VoNodeConfig, KeysAndDefaults) {
  const VoNodeConfig d = loadVoNodeConfig(YAML::Load("{}"));
  EXPECT_EQ(d.initial_pose, InitialPose::kIdentity);
  EXPECT_TRUE(d.publish_tf);
  EXPECT_EQ(d.points_rate, 0.0);
  EXPECT_TRUE(d.trajectory_file.empty());
  const VoNodeConfig c = loadVoNodeConfig(
      YAML::Load("{initial_pose: ground_truth, publish_tf: false, camera_height: 1.1, points_rate: 2}"));
  EXPECT_EQ(c.initial_pose, InitialPose::kGroundTruth);
  EXPECT_FALSE(c.publish_tf);
  EXPECT_TRUE(c.camera_height_given);
  EXPECT_EQ(c.points_rate, 2.0);
  EXPECT_EQ(nodeErrorOf("initial_pose: gt"), "initial_pose: 'gt' is not one of ground_truth, identity");
  EXPECT_EQ(nodeErrorOf("base_frame: odom"), "base_frame: must differ from odom_frame");
  EXPECT_EQ(nodeErrorOf("odom_frame: ''"), "odom_frame: must not be empty");
  EXPECT_EQ(nodeErrorOf("trajectory_period: 0"), "trajectory_period: 0 is outside [0.1, 3600]");
  // The node's keys are exactly those it reads: none of them is also the core's.
  for (const std::string& key : voNodeConfigKeys()) EXPECT_NE(errorOf(key + ": 1"), "") << key;
}

// The defaults describe the simulated vehicle (config/vehicle.yaml, config/sensors.yaml):
// base_link is at axle height, wheel_radius over the ground, and the camera mount_z above it.
TEST(VoNodeConfig, HeightsAreTheSimulatedVehicles) {
  const YAML::Node vehicle = YAML::LoadFile(path("vehicle.yaml"));
  const YAML::Node sensors = YAML::LoadFile(path("sensors.yaml"));
  EXPECT_EQ(VoNodeConfig().base_height, vehicle["wheel_radius"].as<double>());
  EXPECT_NEAR(VoConfig().camera_height,
              vehicle["wheel_radius"].as<double>() + sensors["camera"]["mount_z"].as<double>(), 1e-9);
}
