// Parameters of vo_node that are not the core's (frames, outputs, the start pose, the
// camera's height). ROS-free, so that the config test reads config/vo.yaml with it.
#pragma once

#include <yaml-cpp/yaml.h>

#include <set>
#include <string>
#include <vector>

#include "ssma_config/yaml_reader.h"

namespace ssma_vo {

/// Where odom's origin is.
enum class InitialPose {
  kIdentity,     //!< odom starts at base_link (a robot without ground truth)
  kGroundTruth,  //!< at the ground-truth pose of the first frame (the simulator: VO's odom is the truth's)
};

/// The node's own parameters (the core's are VoConfig). Defaults here, overridden by
/// config/vo.yaml through the private namespace.
struct VoNodeConfig {
  std::string odom_frame = "odom";      //!< frame of /vo/odom, /vo/points and the TF parent
  std::string base_frame = "base_link"; //!< the vehicle's frame (TF child)
  std::string camera_frame;             //!< the camera's frame in TF ("": the images' frame_id)
  bool publish_tf = true;               //!< broadcast odom_frame -> base_frame
  InitialPose initial_pose = InitialPose::kIdentity;
  /// Max s between the first frame and the ground-truth odometry that gives the start pose
  /// (interpolated between the messages around the frame; /ground_truth/odom is 50 Hz).
  double initial_pose_tolerance = 0.1;
  /// m of base_frame above the ground at rest: the simulator's base_link is at axle height,
  /// config/vehicle.yaml's wheel_radius (test_vo_config.cpp checks that they agree). The
  /// camera's height over the ground is the camera's z in base_frame (TF) plus this, unless
  /// `camera_height` is given.
  double base_height = 0.17;
  /// True when the parameters hold `camera_height` (VoConfig's): it then replaces the
  /// height from TF and base_height. Not a key of its own.
  bool camera_height_given = false;
  double points_rate = 0.0;        //!< Hz of ROS time of /vo/points (0: at every keyframe)
  std::string trajectory_file;     //!< TUM trajectory of base_frame in odom_frame ("": none)
  double trajectory_period = 5.0;  //!< s (wall) between rewrites of trajectory_file
  double wheel_max_age = 0.25;     //!< s: a wheel speed farther than this from a frame's stamp is none
};

/// The top-level keys VoNodeConfig owns (the core's loader skips them).
const std::set<std::string>& voNodeConfigKeys();

/// Reads VoNodeConfig from the node's private parameters; throws ssma_config::ConfigError
/// naming a bad key. The remaining keys are the core's (loadVoConfig checks them).
VoNodeConfig loadVoNodeConfig(const YAML::Node& root, std::vector<ssma_config::ConfigOverride>* overrides = nullptr);

std::string toString(InitialPose pose);

}  // namespace ssma_vo
