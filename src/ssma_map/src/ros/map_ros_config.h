// Parameters of map_node that are not the core's (frames, rates, files, the BEV geometry).
#pragma once

#include <yaml-cpp/yaml.h>

#include <set>
#include <string>
#include <vector>

#include "ssma_config/yaml_reader.h"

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
  /// With load_path empty, load `map_path`.ot at start when it exists, so that a node
  /// respawned after a crash goes on from its last save (~save_map or autosave). Off by
  /// default: a map_node started afresh into a folder of an earlier run (ssma map-eval's
  /// out_dir) must not take that run's map. A file that is refused stops the node, as with
  /// load_path, rather than be overwritten by the next save.
  bool resume = false;
  double autosave_period = 0.0;  //!< s of ROS time between automatic ~save_map of a changed map (0: off)
  /// s an input's stamp may lag behind ROS time (older: skipped "stale stamp") and run ahead
  /// of it ("future stamp"). The same limits as the learning nodes'; the decision is
  /// written at ssma_learning.stamp_guard.StampLimits: 5 s is more than any queue holds under
  /// load and half of tf2's 10 s cache, 1 s ten times the lag of a loaded /clock subscriber.
  double max_stamp_age = 5.0;
  double max_stamp_lead = 1.0;  //!< s
  /// Publish ~inputs_processed (std_msgs/UInt64: inputs handled so far, used or skipped)
  /// after every input, so that a player in lockstep (ssma map-eval) sends the next one only
  /// once this one is in the map: the map then does not depend on the machine's timing.
  bool acknowledge = false;
  /// Inputs in stamp order, for a simulator in lockstep (ssma navigate's aware arm): the
  /// proprioceptive and visual inputs wait until both streams have passed their stamp and go
  /// into the map in stamp order; the grids are published for each multiple of
  /// 1/publish_rate s of stamp once every input up to it is in, stamped with it (not on a
  /// timer), so that what a consumer sees at a stamp does not depend on the machine's timing.
  /// ~clear_map drops the inputs stamped up to the clock. Needs both streams.
  bool ordered = false;
  /// Geometry of the visual input (sensor_msgs/Image 32FC3, see BevGrid) for BEVs that come
  /// without their own: the nodes that publish mobility/visual_probs publish the grid's
  /// geometry beside it (mobility/visual_geometry, latched nav_msgs/MapMetaData), which wins.
  /// `visual/` (all four keys or none) is for streams and bags without that topic; with
  /// neither, a visual input is skipped and counted ("no geometry").
  bool visual_given = false;
  double visual_resolution = 0.0;  //!< m per pixel
  double visual_x_min = 0.0;       //!< m, near edge in the BEV frame
  double visual_y_min = 0.0;       //!< m, right edge in the BEV frame
  double visual_ground_z = 0.0;    //!< m, ground plane in the BEV frame
  bool markers = true;              //!< publish /mobility/markers
  int max_marker_voxels = 200000;   //!< cap on marker cubes per update
};

/// The top-level keys NodeConfig owns (the core's loader skips them).
const std::set<std::string>& nodeConfigKeys();

/// Reads NodeConfig from the node's private parameters; throws ConfigError naming a bad key.
NodeConfig loadNodeConfig(const YAML::Node& root, std::vector<ssma_config::ConfigOverride>* overrides = nullptr);

}  // namespace ssma_map
