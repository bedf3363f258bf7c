// map_bench: speed and memory of the mobility map on a synthetic drive, printed as JSON.
//
// A sensor 1 m above wavy ground moves along a winding path; every `spacing` metres it sees a
// camera-like cloud (points spread over a 90 degree fan out to 15 m, denser near, 1% NaN) and
// a bird's-eye view of class probabilities ahead, and the vehicle reports a proprioceptive
// estimate every 0.1 m. Timed separately: point insertion (and, with --baseline, OctoMap's
// own insertPointCloud(discretize, lazy) + updateInnerOccupancy on the same clouds), visual
// and proprioceptive evidence, and the class grid map_node publishes after each scan (kept
// between scans, MobilityMap::exploredClassGrid) against the full grid summed over the whole
// tree every tenth scan (the two must be equal). Memory is OcTree::memoryUsage() per square metre.
//
// With --load FILE.ot it instead times, on that saved map, what map_node does every publish
// period (stats, explored grid spec, class grid, cost grid, class voxels): the cost of a big map.
//
// Usage: map_bench [--config config/map.yaml] [--scans N] [--points N] [--spacing M] [--baseline]
//                  [--mark-unknown-free]   (OctoMap's free-space model instead of the config's)
//                  [--load FILE.ot [--repeat N]]
#include <octomap/OcTree.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <string>

#include "ssma_map/config_loader.h"
#include "ssma_map/mobility_map.h"
#include "map_ros_config.h"

using namespace ssma_map;
using Clock = std::chrono::steady_clock;

namespace {

double ground(double x, double y) {
  return 0.4 * std::sin(0.31 * x) * std::cos(0.23 * y) + 0.15 * std::sin(1.7 * x + 0.5 * y) +
         0.03 * std::sin(4.1 * x) * std::cos(3.7 * y);
}

// Terrain class patches of a few metres.
int terrainClass(double x, double y) {
  const double v = std::sin(0.45 * x + 1.3) + std::cos(0.37 * y - 0.2 * x);
  return v < -0.5 ? 0 : (v < 0.6 ? 1 : 2);
}

struct PathPose {
  double x, y, yaw;
};

PathPose pathAt(double s) {
  const double y = 3.0 * std::sin(s / 15.0);
  return {s, y, std::atan(0.2 * std::cos(s / 15.0))};
}

struct Scan {
  std::vector<Eigen::Vector3f> points;
  Eigen::Vector3d origin;
};

Scan makeScan(const PathPose& p, int n, std::mt19937& rng) {
  Scan s;
  s.origin = Eigen::Vector3d(p.x, p.y, ground(p.x, p.y) + 1.0);
  std::uniform_real_distribution<double> az(-M_PI / 4, M_PI / 4);
  // Elevation uniform between the ray that meets flat ground at 0.7 m and the one at 15 m:
  // the density of a camera's pixel rows.
  std::uniform_real_distribution<double> el(std::atan(1.0 / 15.0), std::atan(1.0 / 0.7));
  std::uniform_real_distribution<double> u(0.0, 1.0);
  s.points.reserve(n);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int i = 0; i < n; ++i) {
    if (u(rng) < 0.01) {
      s.points.emplace_back(nan, nan, nan);  // what a VO front end sends for untracked features
      continue;
    }
    const double a = p.yaw + az(rng), d = 1.0 / std::tan(el(rng));
    const double x = p.x + d * std::cos(a), y = p.y + d * std::sin(a);
    s.points.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(ground(x, y)));
  }
  return s;
}

double seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

long rssBytes() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6)) * 1024;
  return -1;
}

// Times the per-publication work of map_node on a saved map.
int productBench(const MapConfig& config, const std::string& path, int repeat) {
  MobilityMap map(config);
  std::string error;
  if (!map.load(path, &error)) {
    std::fprintf(stderr, "map_bench: %s\n", error.c_str());
    return 1;
  }
  double t_stats = 0, t_spec = 0, t_grid = 0, t_cost = 0, t_voxels = 0;
  size_t voxels = 0, cells = 0;
  MapStats st;
  for (int k = 0; k < repeat; ++k) {
    auto t0 = Clock::now();
    st = map.stats();
    auto t1 = Clock::now();
    const GridSpec spec = map.exploredGridSpec();
    auto t2 = Clock::now();
    const ClassGrid grid = map.classGrid(spec);
    auto t3 = Clock::now();
    const std::vector<int8_t> cost = map.costGrid(grid);
    auto t4 = Clock::now();
    voxels = map.classVoxels().size();
    auto t5 = Clock::now();
    cells = cost.size();
    t_stats += seconds(t0, t1), t_spec += seconds(t1, t2), t_grid += seconds(t2, t3);
    t_cost += seconds(t3, t4), t_voxels += seconds(t4, t5);
  }
  std::printf("{\n  \"map\": \"%s\",\n  \"tree_memory_bytes\": %zu,\n  \"explored_area_m2\": %.1f,\n",
              path.c_str(), st.memory_bytes, st.explored_area_m2);
  std::printf("  \"grid_cells\": %zu,\n  \"class_voxels\": %zu,\n", cells, voxels);
  std::printf("  \"stats_ms\": %.1f,\n  \"explored_grid_spec_ms\": %.1f,\n  \"class_grid_ms\": %.1f,\n",
              1e3 * t_stats / repeat, 1e3 * t_spec / repeat, 1e3 * t_grid / repeat);
  std::printf("  \"cost_grid_ms\": %.1f,\n  \"class_voxels_ms\": %.1f\n}\n", 1e3 * t_cost / repeat,
              1e3 * t_voxels / repeat);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string config_path;
  int scans = 300, points = 8000;
  double spacing = 0.5;
  bool baseline = false, mark_unknown_free = false;
  std::string load_path;
  int repeat = 5;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "map_bench: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--config")
      config_path = next();
    else if (a == "--scans")
      scans = std::stoi(next());
    else if (a == "--points")
      points = std::stoi(next());
    else if (a == "--spacing")
      spacing = std::stod(next());
    else if (a == "--baseline")
      baseline = true;
    else if (a == "--mark-unknown-free")
      mark_unknown_free = true;
    else if (a == "--load")
      load_path = next();
    else if (a == "--repeat")
      repeat = std::stoi(next());
    else {
      std::fprintf(stderr,
                   "usage: map_bench [--config FILE] [--scans N] [--points N] [--spacing M] [--baseline] "
                   "[--mark-unknown-free] [--load FILE.ot [--repeat N]]\n");
      return 2;
    }
  }
  MapConfig config;
  if (!config_path.empty()) {
    try {
      config = loadMapConfigFile(config_path, nodeConfigKeys());  // map_node's own keys are not the map's
    } catch (const ConfigError& e) {
      std::fprintf(stderr, "map_bench: %s\n", e.what());
      return 2;
    }
  }

  if (mark_unknown_free) config.occupancy.mark_unknown_free = true;
  if (!load_path.empty()) return productBench(config, load_path, std::max(1, repeat));

  // Inputs are made up front so that only the map is timed.
  std::mt19937 rng(7);
  std::vector<Scan> clouds;
  size_t total_points = 0, finite_points = 0;
  for (int k = 0; k < scans; ++k) {
    clouds.push_back(makeScan(pathAt(k * spacing), points, rng));
    total_points += clouds.back().points.size();
    for (const auto& p : clouds.back().points) finite_points += p.allFinite();
  }
  const int bev_rows = 80, bev_cols = 80;
  std::vector<std::vector<float>> bevs(scans, std::vector<float>(3 * bev_rows * bev_cols));
  std::vector<Eigen::Isometry3d> bev_poses(scans);
  BevGrid bev;
  bev.rows = bev_rows;
  bev.cols = bev_cols;
  bev.resolution = 0.05;
  bev.x_min = 2.0;
  bev.y_min = -2.0;
  for (int k = 0; k < scans; ++k) {
    const PathPose p = pathAt(k * spacing);
    Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
    t.translation() = Eigen::Vector3d(p.x, p.y, ground(p.x, p.y));
    t.linear() = Eigen::AngleAxisd(p.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    bev_poses[k] = t;
    for (int r = 0; r < bev_rows; ++r)
      for (int c = 0; c < bev_cols; ++c) {
        const Eigen::Vector3d m = t * Eigen::Vector3d(bev.x_min + (bev_rows - 1 - r + 0.5) * bev.resolution,
                                                      bev.y_min + (bev_cols - 1 - c + 0.5) * bev.resolution, 0.0);
        float* q = &bevs[k][3 * (r * bev_cols + c)];
        q[0] = q[1] = q[2] = 0.15f;
        q[terrainClass(m.x(), m.y())] = 0.7f;
      }
  }

  const long rss0 = rssBytes();
  MobilityMap map(config);
  double t_cloud = 0, t_visual = 0, t_proprio = 0, t_kept = 0, t_full = 0, last_full_ms = 0;
  int full_grids = 0;
  bool kept_equal = true;
  size_t visual_columns = 0, proprio_columns = 0, proprio_estimates = 0;
  const int proprio_per_scan = std::max(1, static_cast<int>(std::lround(spacing / 0.1)));
  for (int k = 0; k < scans; ++k) {
    auto t0 = Clock::now();
    map.insertPointCloud(clouds[k].points, clouds[k].origin);
    auto t1 = Clock::now();
    bev.probs = bevs[k].data();
    visual_columns += map.addVisual(bev_poses[k], bev);
    auto t2 = Clock::now();
    for (int j = 0; j < proprio_per_scan; ++j) {
      const PathPose p = pathAt(k * spacing + j * spacing / proprio_per_scan);
      Eigen::Isometry3d base = Eigen::Isometry3d::Identity();
      base.translation() = Eigen::Vector3d(p.x, p.y, ground(p.x, p.y) + config.footprint.base_height);
      base.linear() = Eigen::AngleAxisd(p.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
      std::array<float, 3> probs{0.1f, 0.1f, 0.1f};
      probs[terrainClass(p.x, p.y)] = 0.8f;
      proprio_columns += map.addProprioceptive(base, probs);
      ++proprio_estimates;
    }
    auto t3 = Clock::now();
    t_cloud += seconds(t0, t1);
    t_visual += seconds(t1, t2);
    t_proprio += seconds(t2, t3);
    // What map_node does at each costmap publication: the kept grid, and every tenth scan the
    // full one for comparison (they must be equal bit for bit).
    const ClassGrid& kept = map.exploredClassGrid();
    t_kept += seconds(t3, Clock::now());
    if (k % 10 == 9 || k == scans - 1) {
      const auto t4 = Clock::now();
      const ClassGrid full = map.classGrid(map.exploredGridSpec());
      t_full += seconds(t4, Clock::now());
      ++full_grids;
      kept_equal = kept_equal && full.spec.sameAs(kept.spec) && full.classes == kept.classes &&
                   full.sources == kept.sources && full.probabilities == kept.probabilities;
      last_full_ms = 1e3 * seconds(t4, Clock::now());
    }
  }
  const long rss1 = rssBytes();
  const MapStats st = map.stats();

  double octomap_rate = 0.0;
  if (baseline) {
    octomap::OcTree ref(config.resolution);
    ref.setProbHit(config.occupancy.prob_hit);
    ref.setProbMiss(config.occupancy.prob_miss);
    ref.setClampingThresMin(config.occupancy.clamp_min);
    ref.setClampingThresMax(config.occupancy.clamp_max);
    double t = 0.0;
    for (const Scan& s : clouds) {
      octomap::Pointcloud pc;  // building OctoMap's cloud type (dropping NaN) is not timed
      for (const auto& p : s.points)
        if (p.allFinite()) pc.push_back(p.x(), p.y(), p.z());
      const auto t0 = Clock::now();
      ref.insertPointCloud(pc, octomap::point3d(s.origin.x(), s.origin.y(), s.origin.z()), config.occupancy.max_range,
                           true, true);
      t += seconds(t0, Clock::now());
    }
    const auto t0 = Clock::now();
    ref.updateInnerOccupancy();
    t += seconds(t0, Clock::now());
    octomap_rate = finite_points / t;
  }

  std::printf("{\n");
  std::printf("  \"mark_unknown_free\": %s,\n", config.occupancy.mark_unknown_free ? "true" : "false");
  std::printf("  \"resolution\": %g,\n  \"scans\": %d,\n  \"points_per_scan\": %d,\n", config.resolution, scans,
              points);
  std::printf("  \"points\": %zu,\n  \"finite_points\": %zu,\n", total_points, finite_points);
  std::printf("  \"insert_seconds\": %.3f,\n  \"points_per_second\": %.0f,\n", t_cloud, finite_points / t_cloud);
  if (baseline) std::printf("  \"octomap_insertpointcloud_points_per_second\": %.0f,\n", octomap_rate);
  std::printf("  \"visual_frames_per_second\": %.1f,\n  \"visual_column_updates_per_second\": %.0f,\n",
              scans / t_visual, visual_columns / t_visual);
  std::printf("  \"proprio_estimates_per_second\": %.1f,\n  \"proprio_column_updates_per_second\": %.0f,\n",
              proprio_estimates / t_proprio, proprio_columns / t_proprio);
  std::printf("  \"class_evidence_updates_per_second\": %.0f,\n",
              (visual_columns + proprio_columns) / (t_visual + t_proprio));
  std::printf("  \"kept_grid_ms_per_scan\": %.2f,\n  \"full_grid_ms_mean\": %.2f,\n", 1e3 * t_kept / scans,
              1e3 * t_full / std::max(1, full_grids));
  std::printf("  \"full_grid_ms_last\": %.2f,\n  \"kept_grid_equals_full\": %s,\n", last_full_ms,
              kept_equal ? "true" : "false");
  std::printf("  \"tree_nodes\": %zu,\n  \"tree_memory_bytes\": %zu,\n", st.nodes, st.memory_bytes);
  std::printf("  \"mapped_area_m2\": %.1f,\n  \"explored_area_m2\": %.1f,\n", st.mapped_area_m2, st.explored_area_m2);
  std::printf("  \"bytes_per_mapped_m2\": %.0f,\n", st.memory_bytes / st.mapped_area_m2);
  std::printf("  \"bytes_per_classified_m2\": %.0f,\n", st.memory_bytes / st.explored_area_m2);
  std::printf("  \"rss_growth_bytes\": %ld\n}\n", rss1 - rss0);
  return 0;
}
