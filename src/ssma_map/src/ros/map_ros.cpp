// map_node's set-up and inputs: parameters, stamp and transform checks, the proprioceptive,
// visual (and its geometry) and point-cloud inputs. The outputs are in map_ros_outputs.cpp.
#include "map_ros.h"

#include <nav_msgs/OccupancyGrid.h>
#include <std_msgs/UInt64.h>
#include <tf2_eigen/tf2_eigen.h>
#include <visualization_msgs/MarkerArray.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>

#include "ssma_map/config_loader.h"
#include "ssma_config/xmlrpc_yaml.h"

namespace ssma_map {

namespace {

Eigen::Isometry3d toEigen(const geometry_msgs::Pose& p) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  Eigen::Quaterniond q(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z);
  if (q.norm() < 1e-6) q = Eigen::Quaterniond::Identity();  // an unset orientation: level
  t.linear() = q.normalized().toRotationMatrix();
  return t;
}


bool finite(const geometry_msgs::Pose& p) {
  const auto& x = p.position;
  const auto& q = p.orientation;
  return std::isfinite(x.x) && std::isfinite(x.y) && std::isfinite(x.z) && std::isfinite(q.x) && std::isfinite(q.y) &&
         std::isfinite(q.z) && std::isfinite(q.w);
}

}  // namespace

MapNode::MapNode(ros::NodeHandle& nh, ros::NodeHandle& pnh) : tf_listener_(tf_buffer_) {
  XmlRpc::XmlRpcValue params;
  YAML::Node root(YAML::NodeType::Map);
  if (pnh.getParam("", params)) root = ssma_config::xmlRpcToYaml(params);
  const MapConfig config = loadMapConfig(root, nodeConfigKeys());
  cfg_ = loadNodeConfig(root);
  map_ = MobilityMap(config);
  if (!cfg_.load_path.empty()) {
    std::string error;
    if (!map_.load(cfg_.load_path, &error)) throw std::runtime_error("refusing map file: " + error);
    const MapStats st = map_.stats();
    ROS_INFO("map: loaded %s: %zu nodes, %.1f m^2 with classes", cfg_.load_path.c_str(), st.nodes, st.explored_area_m2);
    grid_dirty_ = markers_dirty_ = true;
  } else if (cfg_.resume) {
    resume();
  }
  if (cfg_.visual_given) {
    geometry_.known = true;
    geometry_.resolution = cfg_.visual_resolution, geometry_.x_min = cfg_.visual_x_min;
    geometry_.y_min = cfg_.visual_y_min, geometry_.ground_z = cfg_.visual_ground_z;
  }
  last_now_ = ros::Time::now();
  // ordered: every boundary's grid reaches a consumer that waits for it (planner_node's costmap_sync)
  const uint32_t grid_queue = cfg_.ordered ? 50 : 1;
  grid_pub_ = nh.advertise<nav_msgs::OccupancyGrid>("mobility/grid", grid_queue, true);
  cost_pub_ = nh.advertise<nav_msgs::OccupancyGrid>("mobility/costmap", grid_queue, true);
  marker_pub_ = nh.advertise<visualization_msgs::MarkerArray>("mobility/markers", 1, true);
  diag_pub_ = nh.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  if (cfg_.acknowledge) ack_pub_ = pnh.advertise<std_msgs::UInt64>("inputs_processed", 100);
  proprio_sub_ = nh.subscribe("mobility/proprio", cfg_.ordered ? 500 : 50, &MapNode::onProprio, this);
  // Ordered, nothing may be lost: the queues hold what a slow map_node has not read yet.
  visual_sub_ = nh.subscribe("mobility/visual_probs", cfg_.ordered ? 200 : 5, &MapNode::onVisual, this);
  cloud_sub_ = nh.subscribe("vo/points", 5, &MapNode::onCloud, this);
  geometry_sub_ = nh.subscribe("mobility/visual_geometry", 5, &MapNode::onVisualGeometry, this);
  save_srv_ = pnh.advertiseService("save_map", &MapNode::onSave, this);
  clear_srv_ = pnh.advertiseService("clear_map", &MapNode::onClear, this);
  if (!cfg_.ordered)  // ordered: the grids go out at the inputs' period boundaries (drainOrdered)
    publish_timer_ = nh.createTimer(ros::Duration(1.0 / cfg_.publish_rate), [this](const ros::TimerEvent&) {
      publishProducts(false);
    });
  diag_timer_ = nh.createTimer(ros::Duration(1.0), [this](const ros::TimerEvent&) { publishDiagnostics(); });
  if (cfg_.autosave_period > 0)
    autosave_timer_ =
        nh.createTimer(ros::Duration(cfg_.autosave_period), [this](const ros::TimerEvent&) { autosave(); });
  ROS_INFO("map: %.2f m voxels, grid %.2f m in '%s'", config.resolution, config.grid.resolution,
           cfg_.map_frame.c_str());
}

ros::Time MapNode::now() {
  const ros::Time t = ros::Time::now();
  if (t < last_now_) {
    ++time_jumps_;
    ROS_WARN("map: ROS time went back %.3f s (a looped bag, a restarted simulator); the map is kept",
             (last_now_ - t).toSec());
  }
  last_now_ = t;
  return t;
}

bool MapNode::stampOk(const ros::Time& stamp, InputCount* count, const char* input) {
  const double age = (now() - stamp).toSec();
  if (age > cfg_.max_stamp_age && !cfg_.ordered) {  // ordered: an input waits for the other stream
    ++count->stale;
    ROS_WARN_THROTTLE(5.0, "map: %s skipped: stamped %.3f s, %.3f s before ROS time (max_stamp_age %.3g s)", input,
                      stamp.toSec(), age, cfg_.max_stamp_age);
    return false;
  }
  if (-age > cfg_.max_stamp_lead) {
    ++count->future;
    ROS_WARN_THROTTLE(5.0, "map: %s skipped: stamped %.3f s, %.3f s after ROS time (max_stamp_lead %.3g s)", input,
                      stamp.toSec(), -age, cfg_.max_stamp_lead);
    return false;
  }
  return true;
}

bool MapNode::lookup(const std::string& frame, const ros::Time& stamp, Eigen::Isometry3d* out, InputCount* count,
                     const char* input) {
  if (frame == cfg_.map_frame) {
    *out = Eigen::Isometry3d::Identity();
    return true;
  }
  // tf_timeout is waited in wall time: tf2's own timeout runs on ROS time, which stands still
  // while a simulator in lockstep waits for a consumer of this map (a deadlock).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(cfg_.tf_timeout);
  for (;;) {
    try {
      *out = tf2::transformToEigen(tf_buffer_.lookupTransform(cfg_.map_frame, frame, stamp));
      return true;
    } catch (const tf2::TransformException& e) {
      if (std::chrono::steady_clock::now() >= deadline) {
        ++count->no_transform;
        ROS_WARN_THROTTLE(5.0, "map: %s skipped, no transform %s <- %s at %.3f: %s", input, cfg_.map_frame.c_str(),
                          frame.c_str(), stamp.toSec(), e.what());
        return false;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

MapNode::Acknowledge::~Acknowledge() {
  ++node->processed_;
  if (!node->cfg_.acknowledge) return;
  std_msgs::UInt64 m;
  m.data = node->processed_;
  node->ack_pub_.publish(m);
}

void MapNode::onProprio(const ssma_msgs::MobilityEstimate::ConstPtr& msg) {
  if (!cfg_.ordered) return addProprio(msg);
  // A window that began before the clear felt the ground before it (a reset vehicle's old place).
  if (msg->header.stamp < proprio_last_) {
    ++out_of_order_;  // a stream that goes back in time would hold the merge: dropped
    return;
  }
  proprio_last_ = msg->header.stamp;  // dropped below or not, the stream has passed its stamp
  const double window = std::max(0.0, static_cast<double>(msg->window_end - msg->window_start));
  if (msg->header.stamp.toSec() - window <= cleared_at_.toSec()) ++dropped_before_clear_;
  else proprio_queue_.push_back(msg);
  drainOrdered();
}

void MapNode::onVisual(const sensor_msgs::Image::ConstPtr& msg) {
  if (!cfg_.ordered) return addVisual(msg);
  if (msg->header.stamp < visual_last_) {
    ++out_of_order_;
    return;
  }
  visual_last_ = msg->header.stamp;
  if (msg->header.stamp <= cleared_at_) ++dropped_before_clear_;
  else visual_queue_.push_back(msg);
  drainOrdered();
}

void MapNode::drainOrdered() {
  const ros::Time watermark = std::min(proprio_last_, visual_last_);
  if (watermark.isZero()) return;  // one stream has not started yet
  for (;;) {
    const bool p = !proprio_queue_.empty() && proprio_queue_.front()->header.stamp <= watermark;
    const bool v = !visual_queue_.empty() && visual_queue_.front()->header.stamp <= watermark;
    if (!p && !v) break;
    // The older first; at the same stamp the proprioceptive estimate.
    const bool take_p = p && (!v || proprio_queue_.front()->header.stamp <= visual_queue_.front()->header.stamp);
    const ros::Time stamp = take_p ? proprio_queue_.front()->header.stamp : visual_queue_.front()->header.stamp;
    if (next_boundary_.isZero()) {
      const double period = 1.0 / cfg_.publish_rate;
      next_boundary_ = ros::Time(std::ceil(stamp.toSec() / period - 1e-9) * period);
    }
    if (next_boundary_ < stamp) publishBoundaries(stamp - ros::Duration(1e-9));
    if (take_p) {
      addProprio(proprio_queue_.front());
      proprio_queue_.pop_front();
    } else {
      addVisual(visual_queue_.front());
      visual_queue_.pop_front();
    }
  }
  publishBoundaries(watermark);
}

void MapNode::publishBoundaries(const ros::Time& upto) {
  if (next_boundary_.isZero()) return;
  const ros::Duration period(1.0 / cfg_.publish_rate);
  while (next_boundary_ <= upto) {
    stamp_override_ = next_boundary_;
    grid_dirty_ = true;  // every boundary, changed or not: a consumer waits for its stamp
    publishProducts(true);
    stamp_override_ = ros::Time();
    next_boundary_ += period;
  }
}

void MapNode::addProprio(const ssma_msgs::MobilityEstimate::ConstPtr& msg) {
  const Acknowledge ack{this};
  ++proprio_.received;
  if (msg->header.frame_id.empty()) {
    ++proprio_.malformed;
    ROS_WARN_THROTTLE(5.0, "map: MobilityEstimate without header.frame_id skipped");
    return;
  }
  bool ok = finite(msg->pose);
  for (const float p : msg->probabilities) ok = ok && std::isfinite(p);
  if (!ok) {
    ++proprio_.nan;
    ROS_WARN_THROTTLE(5.0, "map: MobilityEstimate with NaN/inf probabilities or pose skipped");
    return;
  }
  if (!stampOk(msg->header.stamp, &proprio_, "MobilityEstimate")) return;
  Eigen::Isometry3d frame_in_map;
  if (!lookup(msg->header.frame_id, msg->header.stamp, &frame_in_map, &proprio_, "MobilityEstimate")) return;
  const std::array<float, 3> p = {msg->probabilities[0], msg->probabilities[1], msg->probabilities[2]};
  if (map_.addProprioceptive(frame_in_map * toEigen(msg->pose), p) == 0) {
    ++proprio_.malformed;
    return;
  }
  ++proprio_.used;
  grid_dirty_ = markers_dirty_ = unsaved_ = true;
}

void MapNode::addVisual(const sensor_msgs::Image::ConstPtr& msg) {
  const Acknowledge ack{this};
  ++visual_.received;
  const size_t row_bytes = static_cast<size_t>(msg->width) * 3 * sizeof(float);
  if (msg->encoding != "32FC3" || msg->is_bigendian || msg->header.frame_id.empty() || msg->step < row_bytes ||
      msg->data.size() < static_cast<size_t>(msg->step) * msg->height) {
    ++visual_.malformed;
    ROS_WARN_THROTTLE(5.0, "map: visual input skipped: expected a little-endian 32FC3 image with a frame id, got '%s'",
                      msg->encoding.c_str());
    return;
  }
  if (!stampOk(msg->header.stamp, &visual_, "visual frame")) return;
  if (!geometry_.known) {
    ++visual_.no_geometry;
    ROS_WARN_THROTTLE(5.0, "map: visual input skipped: no mobility/visual_geometry yet (and no visual/ parameters)");
    return;
  }
  if ((geometry_.cols && msg->width != geometry_.cols) || (geometry_.rows && msg->height != geometry_.rows)) {
    ++visual_.malformed;
    ROS_WARN_THROTTLE(5.0, "map: visual input skipped: %ux%u pixels, its geometry says %ux%u", msg->width, msg->height,
                      geometry_.cols, geometry_.rows);
    return;
  }
  Eigen::Isometry3d bev_in_map;
  if (!lookup(msg->header.frame_id, msg->header.stamp, &bev_in_map, &visual_, "visual frame")) return;
  // Rows are copied into a packed float buffer (the message may pad its rows, and its bytes
  // need not be float-aligned).
  std::vector<float> probs(static_cast<size_t>(msg->width) * 3 * msg->height);
  for (uint32_t r = 0; r < msg->height; ++r)
    std::memcpy(&probs[static_cast<size_t>(r) * msg->width * 3], &msg->data[static_cast<size_t>(r) * msg->step],
                row_bytes);
  BevGrid bev;
  bev.rows = static_cast<int>(msg->height);
  bev.cols = static_cast<int>(msg->width);
  bev.resolution = geometry_.resolution;
  bev.x_min = geometry_.x_min;
  bev.y_min = geometry_.y_min;
  bev.ground_z = geometry_.ground_z;
  bev.probs = probs.data();
  map_.addVisual(bev_in_map, bev);
  ++visual_.used;
  grid_dirty_ = markers_dirty_ = unsaved_ = true;
}

void MapNode::onVisualGeometry(const nav_msgs::MapMetaData::ConstPtr& msg) {
  const Acknowledge ack{this};
  ++geometries_received_;
  const auto& p = msg->origin.position;
  if (!(std::isfinite(msg->resolution) && msg->resolution > 0.0f) || msg->width == 0 || msg->height == 0 ||
      !std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
    ++geometries_refused_;
    ROS_WARN_THROTTLE(5.0, "map: mobility/visual_geometry refused: resolution %g, %ux%u, origin (%g, %g, %g)",
                      msg->resolution, msg->width, msg->height, p.x, p.y, p.z);
    return;
  }
  BevGeometry g;
  g.known = true;
  g.resolution = msg->resolution, g.x_min = p.x, g.y_min = p.y, g.ground_z = p.z;
  g.cols = msg->width, g.rows = msg->height;
  if (cfg_.visual_given && (std::abs(g.resolution - cfg_.visual_resolution) > 1e-6 ||
                            std::abs(g.x_min - cfg_.visual_x_min) > 1e-6 || std::abs(g.y_min - cfg_.visual_y_min) > 1e-6 ||
                            std::abs(g.ground_z - cfg_.visual_ground_z) > 1e-6))
    ROS_WARN("map: mobility/visual_geometry (%g m, x_min %g, y_min %g, ground_z %g) replaces the visual/ parameters",
             g.resolution, g.x_min, g.y_min, g.ground_z);
  if (!geometry_.known || geometry_.cols != g.cols || geometry_.rows != g.rows || geometry_.x_min != g.x_min ||
      geometry_.y_min != g.y_min || geometry_.resolution != g.resolution || geometry_.ground_z != g.ground_z)
    ROS_INFO("map: visual input on a %ux%u grid of %g m from (%g, %g) at z %g", g.cols, g.rows, g.resolution, g.x_min,
             g.y_min, g.ground_z);
  geometry_ = g;
}

void MapNode::onCloud(const sensor_msgs::PointCloud2::ConstPtr& msg) {
  const Acknowledge ack{this};
  ++cloud_.received;
  int offset[3] = {-1, -1, -1};
  for (const auto& f : msg->fields) {
    const int axis = f.name == "x" ? 0 : (f.name == "y" ? 1 : (f.name == "z" ? 2 : -1));
    if (axis >= 0 && f.datatype == sensor_msgs::PointField::FLOAT32 && f.count == 1) offset[axis] = f.offset;
  }
  const size_t n = static_cast<size_t>(msg->width) * msg->height;
  if (offset[0] < 0 || offset[1] != offset[0] + 4 || offset[2] != offset[0] + 8 || offset[0] % 4 != 0 ||
      msg->point_step % 4 != 0 || msg->is_bigendian || msg->header.frame_id.empty() ||
      msg->row_step < msg->width * msg->point_step ||
      msg->data.size() < static_cast<size_t>(msg->row_step) * msg->height) {
    ++cloud_.malformed;
    ROS_WARN_THROTTLE(5.0, "map: PointCloud2 skipped: need little-endian float32 x, y, z in a row and a frame id");
    return;
  }
  if (!stampOk(msg->header.stamp, &cloud_, "point cloud")) return;
  Eigen::Isometry3d cloud_in_map, sensor_in_map;
  if (!lookup(msg->header.frame_id, msg->header.stamp, &cloud_in_map, &cloud_, "point cloud")) return;
  sensor_in_map = cloud_in_map;
  if (!cfg_.sensor_frame.empty() &&
      !lookup(cfg_.sensor_frame, msg->header.stamp, &sensor_in_map, &cloud_, "point cloud"))
    return;
  // A packed copy when rows are padded; otherwise the message's own buffer (4-byte aligned).
  const uint8_t* bytes = msg->data.data();
  if (msg->row_step != msg->width * msg->point_step) {
    const size_t row = static_cast<size_t>(msg->width) * msg->point_step;
    scratch_.resize(row * msg->height);
    for (uint32_t r = 0; r < msg->height; ++r) std::memcpy(&scratch_[r * row], &bytes[r * msg->row_step], row);
    bytes = scratch_.data();
  }
  const auto t0 = std::chrono::steady_clock::now();
  const InsertStats st = map_.insertPointCloud(reinterpret_cast<const float*>(bytes + offset[0]), n,
                                               msg->point_step / 4, cloud_in_map, sensor_in_map.translation());
  cloud_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  points_ += st.points - st.dropped_nonfinite;
  nonfinite_points_ += st.dropped_nonfinite;
  ++cloud_.used;
  grid_dirty_ = markers_dirty_ = unsaved_ = true;
}

}  // namespace ssma_map
