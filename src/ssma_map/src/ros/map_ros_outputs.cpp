// map_node's outputs: the grids and markers (for subscribers only), /diagnostics, and the
// map files (~save_map, ~clear_map, autosave, resume). The inputs are in map_ros.cpp.
#include <nav_msgs/OccupancyGrid.h>
#include <visualization_msgs/MarkerArray.h>

#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "map_ros.h"

namespace ssma_map {

namespace {

diagnostic_msgs::KeyValue kv(const std::string& key, double value) {
  diagnostic_msgs::KeyValue k;
  k.key = key;
  std::ostringstream s;
  s << value;
  k.value = s.str();
  return k;
}

}  // namespace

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

void MapNode::publishProducts(bool grids_always, bool markers_always) {
  // Lazy, as ROS publishers go: a product nobody subscribes to is not built (the marker cubes
  // take ~135 ms of tree walking at 9,000 m2, and a latched publisher serialises every message
  // even without subscribers). It stays dirty, so a subscriber that connects later gets the
  // current map at the next period, after the latched (possibly older) copy.
  const bool grid =
      grid_dirty_ && (grids_always || grid_pub_.getNumSubscribers() > 0 || cost_pub_.getNumSubscribers() > 0);
  const bool markers = cfg_.markers && markers_dirty_ && (markers_always || marker_pub_.getNumSubscribers() > 0);
  if (grid) {
    grid_dirty_ = false;
    const ClassGrid& classes = map_.exploredClassGrid();
    const GridSpec& spec = classes.spec;
    nav_msgs::OccupancyGrid m;
    m.header.stamp = stamp_override_.isZero() ? ros::Time::now() : stamp_override_;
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
  if (cfg_.ordered) {
    s.values.push_back(kv("ordered: dropped before a clear", dropped_before_clear_));
    s.values.push_back(kv("ordered: dropped out of order", out_of_order_));
    s.values.push_back(kv("ordered: waiting", proprio_queue_.size() + visual_queue_.size()));
  }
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
  if (cfg_.ordered) {  // what was stamped before the clear never enters the new map
    cleared_at_ = now();
    dropped_before_clear_ += proprio_queue_.size() + visual_queue_.size();
    proprio_queue_.clear();
    visual_queue_.clear();
  }
  map_.clear();
  unsaved_ = true;    // an autosave then holds the empty map, which a respawned node resumes
  grid_dirty_ = markers_dirty_ = true;
  publishProducts(true, true);  // empty grids and markers tell consumers the old ones are gone
  res.success = true;
  res.message = "map cleared";
  return true;
}

}  // namespace ssma_map
