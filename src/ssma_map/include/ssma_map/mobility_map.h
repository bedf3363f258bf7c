// MobilityMap: the ROS-free mobility layer. It fuses proprioceptive estimates (under the
// vehicle's footprint), visual bird's-eye-view probabilities (ahead of it) and point clouds
// (occupancy) into a MobilityOcTree, and derives the 2D class grid and costmap.
//
// Fusion rules. Each voxel holds, per class c, accumulated evidence
//   e_c += w * (log max(p_c, prob_floor) - log prior_c)
// normalised so that the best class has 0; a class cannot fall more than class_clamp
// behind (so the map can still change). The proprioceptive estimate is the reference (the
// paper: "the ground truth will always be provided by the proprioception"): it has the
// largest weight and saturates at class_clamp, while visual evidence saturates at
// visual_clamp on its own and is scaled by visual_on_proprio_scale on voxels the vehicle has
// already driven over. The posterior of a column is prior * exp(sum of its voxels' e).
//
// 2.5-D placement. Mobility is a property of the ground surface, so evidence goes to one voxel
// per (x, y) column: the topmost occupied voxel within surface_search of the height the
// input implies (the footprint plane under base_link, the BEV ground plane), or the voxel at
// that height when the column has no occupied voxel yet. The 2D grid sums the evidence of
// a column's voxels, so a height that drifts between observations splits the evidence but
// does not lose it; keeping it in the surface voxel costs no extra node in a mapped column.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ssma_map/class_grid.h"
#include "ssma_map/map_config.h"
#include "ssma_map/mobility_octree.h"
#include "ssma_map/point_cloud_integrator.h"

namespace ssma_map {

/// A bird's-eye-view image of class probabilities. Pixel (row r, col c) is centred, in the
/// BEV frame (x forward, y left, z up), at
///   x = x_min + (rows - 1 - r + 0.5) * resolution,  y = y_min + (cols - 1 - c + 0.5) * resolution,
///   z = ground_z,
/// i.e. the image seen from above with the vehicle's forward direction up: row 0 is the
/// farthest row, column 0 the leftmost.
struct BevGrid {
  int rows = 0;
  int cols = 0;
  double resolution = 0.05;      //!< m per pixel
  double x_min = 0.0;            //!< m, near edge of the image in the BEV frame
  double y_min = 0.0;            //!< m, right edge of the image in the BEV frame
  double ground_z = 0.0;         //!< m, height of the ground plane in the BEV frame
  const float* probs = nullptr;  //!< rows * cols * 3 floats, row-major: P(low), P(medium), P(high)
  /// rows * cols bytes, non-zero where the pixel was observed; nullptr: all observed. Pixels
  /// with non-finite or all-zero probabilities are skipped either way.
  const uint8_t* valid = nullptr;
};

/// Size and coverage of the map.
struct MapStats {
  size_t nodes = 0;               //!< octree nodes
  size_t memory_bytes = 0;        //!< OcTree::memoryUsage(): nodes and child arrays
  double mapped_area_m2 = 0.0;    //!< area of the (x, y) columns holding any known voxel
  double explored_area_m2 = 0.0;  //!< area of the columns holding class evidence
};

/// One voxel with class evidence, for visualisation.
struct ClassVoxel {
  Eigen::Vector3d centre;
  double size;  //!< m, edge of the (possibly pruned) voxel
  int label;    //!< most likely class of the voxel's own evidence
};

class MobilityMap {
 public:
  /// An empty map; `config` is assumed validated (config_loader.h).
  explicit MobilityMap(const MapConfig& config = MapConfig());

  /// Inserts `n` points (x, y, z floats every `stride` floats from `xyz`) given in a frame
  /// that `cloud_to_map` maps into `map`, with rays from `sensor_origin` (map frame).
  /// Non-finite points are dropped and counted.
  InsertStats insertPointCloud(const float* xyz, size_t n, size_t stride, const Eigen::Isometry3d& cloud_to_map,
                               const Eigen::Vector3d& sensor_origin);
  /// The same for points already in the map frame.
  InsertStats insertPointCloud(const std::vector<Eigen::Vector3f>& points, const Eigen::Vector3d& sensor_origin);

  /// Adds a proprioceptive estimate for the ground under the footprint of `base_in_map`
  /// with the configured footprint and weight. Returns the number of columns updated.
  size_t addProprioceptive(const Eigen::Isometry3d& base_in_map, const std::array<float, 3>& probs);
  /// The same with an explicit footprint and weight.
  size_t addProprioceptive(const Eigen::Isometry3d& base_in_map, const std::array<float, 3>& probs,
                           const FootprintConfig& footprint, double weight);

  /// Adds a visual BEV frame whose frame sits at `bev_in_map`, with the configured weight and
  /// range. Pixels falling into the same voxel are averaged first (one update per voxel and
  /// frame, however fine the BEV). Returns the number of voxels updated.
  size_t addVisual(const Eigen::Isometry3d& bev_in_map, const BevGrid& bev);
  /// The same with an explicit weight and maximum range (m from the BEV origin; <= 0: any).
  size_t addVisual(const Eigen::Isometry3d& bev_in_map, const BevGrid& bev, double weight, double max_range);

  /// The class grid over `spec` (columns are assigned to the cell containing their centre).
  ClassGrid classGrid(const GridSpec& spec) const;
  /// The grid spec on the configured lattice (grid resolution and anchor) that just covers
  /// every column with class evidence; width = height = 0 when there is none.
  GridSpec exploredGridSpec() const;
  /// classGrid(exploredGridSpec()), kept between calls: only the cells whose columns changed
  /// since the last call are summed again (what map_node publishes at 5 Hz; a full grid walks
  /// every leaf, ~20 ms at 1,700 m^2). The reference stays valid until the next call.
  const ClassGrid& exploredClassGrid();
  /// Costs 0-100 (-1 unexplored) of a class grid with the configured class costs.
  std::vector<int8_t> costGrid(const ClassGrid& grid) const;
  /// Every voxel with class evidence (pruned voxels once, with their size).
  std::vector<ClassVoxel> classVoxels() const;

  /// Removes everything.
  void clear();
  /// Writes `<base>.ot` (occupancy and classes, MobilityOcTree) and `<base>.bt` (occupancy
  /// only, an OctoMap OcTree that octovis and the octomap tools open), each atomically
  /// (ssma_config/atomic_file.h: a save killed at any point leaves each file whole, old or new).
  /// On failure returns false and says why in `error`.
  bool save(const std::string& base, std::string* error) const;
  /// Replaces the map with the .ot file at `path`. A missing, empty, corrupt, truncated or
  /// foreign file (a .bt included), or one of another resolution, is refused (false, map
  /// unchanged, `error` = "<path>: <reason>"; see MobilityOcTree::readMobilityTree).
  bool load(const std::string& path, std::string* error);

  /// Size and coverage (walks the tree: call at diagnostic rate, not per message).
  MapStats stats() const;
  /// The octree (read-only).
  const MobilityOcTree& tree() const { return *tree_; }
  /// The configuration in use.
  const MapConfig& config() const { return config_; }

 private:
  std::unique_ptr<MobilityOcTree> makeTree(double resolution) const;
  void configureTree(MobilityOcTree& tree) const;
  octomap::OcTreeKey surfaceKey(double x, double y, double z) const;
  std::array<float, 3> logRatio(const float* probs, double weight) const;
  void applyMerged(std::vector<EvidenceUpdate>& updates);
  /// Fills the cells (cc0..cc1, cr0..cr1) of `grid` (inclusive) from the tree, all else untouched.
  void classCells(ClassGrid& grid, int cc0, int cr0, int cc1, int cr1) const;

  MapConfig config_;
  std::unique_ptr<MobilityOcTree> tree_;
  PointCloudIntegrator integrator_;
  EvidenceRule rule_;
  std::array<double, 3> log_prior_;
  ClassGrid grid_cache_;  //!< exploredClassGrid()'s last result
  bool grid_cache_valid_ = false;
};

}  // namespace ssma_map
