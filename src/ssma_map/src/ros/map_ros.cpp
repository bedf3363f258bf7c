#include "map_ros.h"

#include <std_msgs/UInt64.h>

#include <nav_msgs/OccupancyGrid.h>
#include <tf2_eigen/tf2_eigen.h>
#include <visualization_msgs/MarkerArray.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <sstream>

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

diagnostic_msgs::KeyValue kv(const std::string& key, double value) {
  diagnostic_msgs::KeyValue k;
  k.key = key;
  std::ostringstream s;
  s << value;
  k.value = s.str();
  return k;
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
  grid_pub_ = nh.advertise<nav_msgs::OccupancyGrid>("mobility/grid", 1, true);
  cost_pub_ = nh.advertise<nav_msgs::OccupancyGrid>("mobility/costmap", 1, true);
  marker_pub_ = nh.advertise<visualization_msgs::MarkerArray>("mobility/markers", 1, true);
  diag_pub_ = nh.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  if (cfg_.acknowledge) ack_pub_ = pnh.advertise<std_msgs::UInt64>("inputs_processed", 100);
  proprio_sub_ = nh.subscribe("mobility/proprio", 50, &MapNode::onProprio, this);
  visual_sub_ = nh.subscribe("mobility/visual_probs", 5, &MapNode::onVisual, this);
  cloud_sub_ = nh.subscribe("vo/points", 5, &MapNode::onCloud, this);
  geometry_sub_ = nh.subscribe("mobility/visual_geometry", 5, &MapNode::onVisualGeometry, this);
  save_srv_ = pnh.advertiseService("save_map", &MapNode::onSave, this);
  clear_srv_ = pnh.advertiseService("clear_map", &MapNode::onClear, this);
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

void MapNode::resume() {
  const std::string path = mapBase() + ".ot";
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    ROS_INFO("map: resume: no %s yet, starting empty", path.c_str());
    return;
  }
  std::string error;
  if (!map_.load(path, &error)) throw std::runtime_error("refusing map file to resume: " + error);
  const MapStats st = map_.stats();
  ROS_INFO("map: resumed from %s: %zu nodes, %.1f m^2 with classes", path.c_str(), st.nodes, st.explored_area_m2);
  resumed_from_ = path;
  grid_dirty_ = markers_dirty_ = true;
}

void MapNode::autosave() {
  if (!unsaved_) return;
  std_srvs::Trigger::Request req;
  std_srvs::Trigger::Response res;
  onSave(req, res);  // logs what it wrote, or why it failed
  if (!res.success) return;
  unsaved_ = false;
  ++autosaves_;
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
  if (age > cfg_.max_stamp_age) {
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
  try {
    *out =
        tf2::transformToEigen(tf_buffer_.lookupTransform(cfg_.map_frame, frame, stamp, ros::Duration(cfg_.tf_timeout)));
    return true;
  } catch (const tf2::TransformException& e) {
    ++count->no_transform;
    ROS_WARN_THROTTLE(5.0, "map: %s skipped, no transform %s <- %s at %.3f: %s", input, cfg_.map_frame.c_str(),
                      frame.c_str(), stamp.toSec(), e.what());
    return false;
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

void MapNode::onVisual(const sensor_msgs::Image::ConstPtr& msg) {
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

void MapNode::publishProducts(bool always) {
  // Lazy, as ROS publishers go: a product nobody subscribes to is not built (at 9,000 m2 the
  // grids take ~90 ms and the marker cubes ~135 ms of tree walking each). It stays dirty, so a
  // subscriber that connects later gets the current map at the next period, after the latched
  // (possibly older) copy. `always`: publish regardless (clear_map's empty grids).
  const bool grid = grid_dirty_ && (always || grid_pub_.getNumSubscribers() > 0 || cost_pub_.getNumSubscribers() > 0);
  const bool markers = cfg_.markers && markers_dirty_ && (always || marker_pub_.getNumSubscribers() > 0);
  if (grid) {
    grid_dirty_ = false;
    const GridSpec spec = map_.exploredGridSpec();
    const ClassGrid classes = map_.classGrid(spec);
    nav_msgs::OccupancyGrid m;
    m.header.stamp = ros::Time::now();
    m.header.frame_id = cfg_.map_frame;
    m.info.map_load_time = m.header.stamp;
    m.info.resolution = static_cast<float>(spec.resolution);
    m.info.width = static_cast<uint32_t>(spec.width);
    m.info.height = static_cast<uint32_t>(spec.height);
    m.info.origin.position.x = spec.origin_x - 0.5 * spec.resolution;
    m.info.origin.position.y = spec.origin_y - 0.5 * spec.resolution;
    m.info.origin.orientation.w = 1.0;
    m.data = classes.classes;
    grid_pub_.publish(m);
    m.data = map_.costGrid(classes);
    cost_pub_.publish(m);
  }
  if (markers) {
    markers_dirty_ = false;
    publishMarkers();
  }
}

void MapNode::publishMarkers() {
  static const float kColors[3][3] = {{0.9f, 0.1f, 0.1f}, {0.95f, 0.85f, 0.1f}, {0.1f, 0.75f, 0.2f}};
  visualization_msgs::MarkerArray array;
  const double res = map_.tree().getResolution();
  for (int c = 0; c < 3; ++c) {
    visualization_msgs::Marker mk;
    mk.header.frame_id = cfg_.map_frame;
    mk.header.stamp = ros::Time::now();
    mk.ns = "mobility";
    mk.id = c;
    mk.type = visualization_msgs::Marker::CUBE_LIST;
    mk.action = visualization_msgs::Marker::ADD;
    mk.pose.orientation.w = 1.0;
    mk.scale.x = mk.scale.y = mk.scale.z = res;
    mk.color.r = kColors[c][0], mk.color.g = kColors[c][1], mk.color.b = kColors[c][2], mk.color.a = 1.0f;
    array.markers.push_back(mk);
  }
  size_t total = 0;
  for (const ClassVoxel& v : map_.classVoxels()) {
    // A merged voxel is drawn as its top layer of leaf-sized cubes: the ground surface.
    const int n = static_cast<int>(std::lround(v.size / res));
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n && total < static_cast<size_t>(cfg_.max_marker_voxels); ++j, ++total) {
        geometry_msgs::Point p;
        p.x = v.centre.x() + (i - 0.5 * (n - 1)) * res;
        p.y = v.centre.y() + (j - 0.5 * (n - 1)) * res;
        p.z = v.centre.z() + 0.5 * (n - 1) * res;
        array.markers[v.label].points.push_back(p);
      }
    }
  }
  for (auto& mk : array.markers)
    if (mk.points.empty()) mk.action = visualization_msgs::Marker::DELETE;
  marker_pub_.publish(array);
}

void MapNode::publishDiagnostics() {
  const MapStats st = map_.stats();
  diagnostic_msgs::DiagnosticStatus s;
  s.name = ros::this_node::getName() + ": inputs";
  s.hardware_id = "ssma_map";
  now();  // a jump back is counted even while no input arrives
  const InputCount* inputs[] = {&proprio_, &visual_, &cloud_};
  InputCount all;
  for (const InputCount* c : inputs) {
    all.no_transform += c->no_transform, all.malformed += c->malformed, all.nan += c->nan;
    all.stale += c->stale, all.future += c->future, all.no_geometry += c->no_geometry;
  }
  const bool warn = all.skipped() > last_skipped_ || time_jumps_ > last_time_jumps_;
  s.level = warn ? diagnostic_msgs::DiagnosticStatus::WARN : diagnostic_msgs::DiagnosticStatus::OK;
  if (all.no_transform > last_no_transform_)
    s.message = "inputs skipped: transform not available";
  else if (all.skipped() > last_skipped_)
    s.message = "inputs skipped (see the counts)";
  else
    s.message = time_jumps_ > last_time_jumps_ ? "ROS time went back" : "ok";
  last_no_transform_ = all.no_transform, last_skipped_ = all.skipped(), last_time_jumps_ = time_jumps_;
  const char* names[] = {"proprio", "visual", "cloud"};
  for (int i = 0; i < 3; ++i) {
    const std::string p(names[i]);
    const InputCount* c = inputs[i];
    s.values.push_back(kv(p + " received", c->received));
    s.values.push_back(kv(p + " used", c->used));
    s.values.push_back(kv(p + " skipped no transform", c->no_transform));
    s.values.push_back(kv(p + " skipped malformed", c->malformed));
    s.values.push_back(kv(p + " skipped nan", c->nan));
    s.values.push_back(kv(p + " skipped stale stamp", c->stale));
    s.values.push_back(kv(p + " skipped future stamp", c->future));
  }
  s.values.push_back(kv("visual skipped no geometry", visual_.no_geometry));
  s.values.push_back(kv("visual geometry received", geometries_received_));
  s.values.push_back(kv("visual geometry refused", geometries_refused_));
  s.values.push_back(kv("skipped no transform", all.no_transform));
  s.values.push_back(kv("skipped malformed", all.malformed));
  s.values.push_back(kv("skipped nan", all.nan));
  s.values.push_back(kv("skipped stale stamp", all.stale));
  s.values.push_back(kv("skipped future stamp", all.future));
  s.values.push_back(kv("time jumped back", time_jumps_));
  s.values.push_back(kv("max stamp age s", cfg_.max_stamp_age));
  s.values.push_back(kv("max stamp lead s", cfg_.max_stamp_lead));
  s.values.push_back(kv("autosaves", autosaves_));
  diagnostic_msgs::KeyValue resumed;
  resumed.key = "resumed from";
  resumed.value = resumed_from_;
  s.values.push_back(resumed);
  s.values.push_back(kv("points inserted", points_));
  s.values.push_back(kv("points dropped non-finite", nonfinite_points_));
  s.values.push_back(kv("points per second", cloud_seconds_ > 0 ? points_ / cloud_seconds_ : 0.0));
  s.values.push_back(kv("tree nodes", st.nodes));
  s.values.push_back(kv("tree memory MB", st.memory_bytes / 1e6));
  s.values.push_back(kv("mapped area m2", st.mapped_area_m2));
  s.values.push_back(kv("explored area m2", st.explored_area_m2));
  diagnostic_msgs::DiagnosticArray a;
  a.header.stamp = ros::Time::now();
  a.status.push_back(s);
  diag_pub_.publish(a);
}

std::string MapNode::mapBase() const {
  if (!cfg_.map_path.empty()) return cfg_.map_path;
  const char* home = std::getenv("ROS_HOME");
  const char* user = std::getenv("HOME");
  const std::string dir = home ? home : (user ? std::string(user) + "/.ros" : ".");
  return dir + "/ssma_map";
}

bool MapNode::onSave(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  const std::string base = mapBase();
  std::string error;
  if (!map_.save(base, &error)) {
    res.success = false;
    res.message = error;
    ROS_ERROR("map: save failed: %s", error.c_str());
    return true;
  }
  res.message = "wrote " + base + ".ot and " + base + ".bt";
  const GridSpec spec = map_.exploredGridSpec();
  if (spec.size() > 0) {
    try {
      saveClassGrid(map_.classGrid(spec), base + "_grid");
      res.message += " and " + base + "_grid/";
    } catch (const std::exception& e) {
      res.success = false;
      res.message += "; class grid export failed: " + std::string(e.what());
      ROS_ERROR("map: %s", res.message.c_str());
      return true;
    }
  }
  res.success = true;
  ROS_INFO("map: %s", res.message.c_str());
  return true;
}

bool MapNode::onClear(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  map_.clear();
  unsaved_ = true;    // an autosave then holds the empty map, which a respawned node resumes
  grid_dirty_ = markers_dirty_ = true;
  publishProducts(true);  // empty grids tell consumers the old ones are gone
  res.success = true;
  res.message = "map cleared";
  return true;
}

}  // namespace ssma_map
