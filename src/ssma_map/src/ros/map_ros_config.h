// Parameters of map_node that are not the core's (frames, rates, files, the BEV geometry).
#pragma once

#include <yaml-cpp/yaml.h>

#include <set>
#include <string>

namespace ssma_map {

/// The node's own parameters (the core's are MapConfig). Defaults here, overridden by
/// config/map.yaml through the private namespace.
struct NodeConfig {
  std::string map_frame = "map";  //!< fixed frame of the map and its products
  double publish_rate = 1.0;      //!< Hz of grid, costmap and markers
  double tf_timeout = 0.1;        //!< s to wait for an input's transform before skipping it
  std::string sensor_frame;       //!< frame whose origin is the rays' origin ("": the cloud's frame)
  std::string map_path;           //!< base name of ~save_map files ("": $ROS_HOME/ssma_map)
  std::string load_path;          //!< .ot file loaded at start ("": none)
  /// Publish ~inputs_processed (std_msgs/UInt64: inputs handled so far, used or skipped)
  /// after every input, so that a player in lockstep (ssma map-eval) sends the next one only
  /// once this one is in the map: the map then does not depend on the machine's timing.
  bool acknowledge = false;
  // Geometry of the visual input (sensor_msgs/Image 32FC3), see BevGrid.
  double visual_resolution = 0.05;  //!< m per pixel
  double visual_x_min = 2.0;        //!< m, near edge in the BEV frame
  double visual_y_min = -2.0;       //!< m, right edge in the BEV frame
  double visual_ground_z = 0.0;     //!< m, ground plane in the BEV frame
  bool markers = true;              //!< publish /mobility/markers
  int max_marker_voxels = 200000;   //!< cap on marker cubes per update
};

/// The top-level keys NodeConfig owns (the core's loader skips them).
const std::set<std::string>& nodeConfigKeys();

/// Reads NodeConfig from the node's private parameters; throws ConfigError naming a bad key.
NodeConfig loadNodeConfig(const YAML::Node& root);

}  // namespace ssma_map
