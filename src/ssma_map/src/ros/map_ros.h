// ROS layer of the mobility map: parameters -> MapConfig/NodeConfig, messages -> MobilityMap
// calls, 2D products and markers out, save/clear services, input accounting on /diagnostics.
//
// Inputs
//   mobility/proprio       ssma_msgs/MobilityEstimate; `pose` is in header.frame_id
//   mobility/visual_probs  sensor_msgs/Image, encoding 32FC3: P(low), P(medium), P(high) per
//                          pixel of a bird's-eye view in the frame header.frame_id (looked up
//                          at header.stamp) on the grid of mobility/visual_geometry (or the
//                          `visual/` parameters for BEVs without it); NaN or all-zero pixels
//                          are "not observed"
//   mobility/visual_geometry  nav_msgs/MapMetaData (latched, from visual_node and ssl_node):
//                          resolution, width x height = the BEV's columns x rows, and
//                          origin.position = (x_min, y_min, ground_z) of BevGrid, the near-right
//                          corner of the grid in the BEV's frame (image row 0 is the far edge,
//                          column 0 the left: a mirror of an OccupancyGrid's layout, so the
//                          orientation is not used)
//   vo/points              sensor_msgs/PointCloud2 with float32 x, y, z; rays start at the
//                          origin of `sensor_frame` (default: the cloud's frame)
// Outputs (latched grids)
//   mobility/grid          nav_msgs/OccupancyGrid: class id 0 low, 1 medium, 2 high, -1 unexplored
//   mobility/costmap       nav_msgs/OccupancyGrid: 0-100, -1 unexplored
//   mobility/markers       visualization_msgs/MarkerArray: CUBE_LISTs red low, yellow medium, green high
//   /diagnostics           counts of inputs used and skipped, by reason: no transform, malformed,
//                          NaN/inf (an estimate's probabilities or pose), a stamp more than
//                          max_stamp_age behind or max_stamp_lead ahead of ROS time; ROS time
//                          going back ("time jumped back": counted, the map is kept)
//   ~inputs_processed      std_msgs/UInt64 after every input, with ~acknowledge (for a lockstep player)
// Services: ~save_map, ~clear_map (std_srvs/Trigger); autosave every autosave_period s, and
// with `resume` the last save is loaded at start (NodeConfig).
#pragma once

#include <diagnostic_msgs/DiagnosticArray.h>
#include <nav_msgs/MapMetaData.h>
#include <ros/ros.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <Eigen/Geometry>
#include <deque>
#include <string>

#include "map_ros_config.h"
#include "ssma_map/mobility_map.h"
#include "ssma_msgs/MobilityEstimate.h"

namespace ssma_map {

class MapNode {
 public:
  /// Reads and validates the private parameters and loads `load_path` if set (or, with
  /// `resume`, `map_path`.ot if it exists). Throws ConfigError naming a bad key,
  /// std::runtime_error when the map file is refused.
  MapNode(ros::NodeHandle& nh, ros::NodeHandle& pnh);

 private:
  /// Per-input accounting, published on /diagnostics.
  struct InputCount {
    uint64_t received = 0;
    uint64_t used = 0;
    uint64_t no_transform = 0;  //!< skipped: the transform was not available in time
    uint64_t malformed = 0;     //!< skipped: bad encoding, empty frame id, invalid values
    uint64_t nan = 0;           //!< skipped: NaN/inf probabilities or pose (proprio)
    uint64_t stale = 0;         //!< skipped: stamped more than max_stamp_age before ROS time
    uint64_t future = 0;        //!< skipped: stamped more than max_stamp_lead after ROS time
    uint64_t no_geometry = 0;   //!< skipped: a BEV before any geometry (visual)
    uint64_t skipped() const { return no_transform + malformed + nan + stale + future + no_geometry; }
  };
  /// The BEV grid of the visual input (BevGrid less its pixels).
  struct BevGeometry {
    bool known = false;
    double resolution = 0.0, x_min = 0.0, y_min = 0.0, ground_z = 0.0;
    uint32_t cols = 0, rows = 0;  //!< 0: any (the `visual/` parameters give no size)
  };

  void onProprio(const ssma_msgs::MobilityEstimate::ConstPtr& msg);
  void onVisual(const sensor_msgs::Image::ConstPtr& msg);
  void addProprio(const ssma_msgs::MobilityEstimate::ConstPtr& msg);
  void addVisual(const sensor_msgs::Image::ConstPtr& msg);
  /// NodeConfig::ordered: the inputs both streams have passed, in stamp order, and the grids of
  /// each period boundary once every input up to it is in.
  void drainOrdered();
  void publishBoundaries(const ros::Time& upto);
  void onVisualGeometry(const nav_msgs::MapMetaData::ConstPtr& msg);
  void onCloud(const sensor_msgs::PointCloud2::ConstPtr& msg);
  bool onSave(std_srvs::Trigger::Request& req, std_srvs::Trigger::Response& res);
  bool onClear(std_srvs::Trigger::Request& req, std_srvs::Trigger::Response& res);
  /// grids_always: publish the grids whether or not anyone listens (a consumer waits for each
  /// boundary's stamp); markers_always: the markers too (a clear's DELETE).
  void publishProducts(bool grids_always, bool markers_always = false);
  void publishMarkers();
  void publishDiagnostics();
  /// false (counted in `count`) when `stamp` is too far from ROS time (NodeConfig::max_stamp_*).
  bool stampOk(const ros::Time& stamp, InputCount* count, const char* input);
  /// ROS time, counting a jump back since the previous reading.
  ros::Time now();
  /// Loads `map_path`.ot when it exists (NodeConfig::resume); std::runtime_error when it is refused.
  void resume();
  void autosave();
  /// map <- frame at stamp; false (and counted in `count`) when it is not available in time.
  bool lookup(const std::string& frame, const ros::Time& stamp, Eigen::Isometry3d* out, InputCount* count,
              const char* input);
  std::string mapBase() const;

  NodeConfig cfg_;
  MobilityMap map_;
  tf2_ros::Buffer tf_buffer_;
  tf2_ros::TransformListener tf_listener_;
  ros::Subscriber proprio_sub_, visual_sub_, cloud_sub_, geometry_sub_;
  BevGeometry geometry_;            //!< what visual inputs are placed on
  uint64_t geometries_received_ = 0, geometries_refused_ = 0;
  ros::Publisher grid_pub_, cost_pub_, marker_pub_, diag_pub_, ack_pub_;
  uint64_t processed_ = 0;  //!< inputs handled (used or skipped), for ~inputs_processed
  /// Publishes ~inputs_processed when it goes out of scope (every return of a callback).
  struct Acknowledge {
    MapNode* node;
    ~Acknowledge();
  };
  ros::ServiceServer save_srv_, clear_srv_;
  ros::Timer publish_timer_, diag_timer_, autosave_timer_;
  InputCount proprio_, visual_, cloud_;
  uint64_t points_ = 0, nonfinite_points_ = 0, last_no_transform_ = 0, last_skipped_ = 0;
  uint64_t time_jumps_ = 0, last_time_jumps_ = 0, autosaves_ = 0;
  bool unsaved_ = false;  //!< the map changed since the last autosave
  ros::Time last_now_;
  std::string resumed_from_;  //!< the file loaded by resume ("": none)
  double cloud_seconds_ = 0.0;
  bool grid_dirty_ = false;     //!< the map changed since the grids were last published
  bool markers_dirty_ = false;  //!< ... since the markers were
  std::vector<uint8_t> scratch_;
  // NodeConfig::ordered
  std::deque<ssma_msgs::MobilityEstimate::ConstPtr> proprio_queue_;
  std::deque<sensor_msgs::Image::ConstPtr> visual_queue_;
  ros::Time proprio_last_, visual_last_;  //!< the newest stamp received of each stream
  ros::Time next_boundary_;               //!< the next grid stamp (zero: from the first input)
  ros::Time cleared_at_;                  //!< inputs stamped up to here are dropped (~clear_map)
  uint64_t dropped_before_clear_ = 0, out_of_order_ = 0;
  ros::Time stamp_override_;  //!< the stamp of the grids published now (zero: ROS time)
};

}  // namespace ssma_map
