// Configuration of the mobility map core. The in-class values are the one source of
// defaults; config/map.yaml overrides them (see config_loader.h).
#pragma once

#include <array>

namespace ssma_map {

/// OctoMap's sensor model for point clouds.
struct OccupancyConfig {
  double prob_hit = 0.7;   //!< occupancy probability of an endpoint voxel per observation
  double prob_miss = 0.4;  //!< occupancy probability of a voxel a ray passes through
  /// Lower clamping bound. OctoMap's default is 0.12 (five misses to saturate); at 0.4 one
  /// miss saturates free space, so observed air is uniform and prunes: 31% less tree memory
  /// in map_bench (13.0 instead of 18.8 KB per mapped m^2), and the mobility layer does not
  /// use graded free-space confidence. A hit still turns such a voxel occupied (p 0.61).
  double clamp_min = 0.4;
  double clamp_max = 0.97;  //!< upper clamping bound (OctoMap's default)
  double max_range = 15.0;  //!< m; longer rays mark free space up to this range only (<= 0: unlimited)
  /// true: OctoMap's ray model, every voxel a ray passes becomes a (free) node. false: a ray
  /// lowers the occupancy of voxels the tree already holds (so obstacles and ground that are
  /// seen through are still cleared) and leaves unknown space unknown. No product of the
  /// mobility layer reads free space (the grids read class evidence, which lives in the
  /// occupied ground voxels), and the free voxels just above a surface are most of the tree:
  /// false takes map_bench from 13.0 to 8.2 KB per mapped m^2. The .bt export then holds
  /// occupied and cleared voxels only.
  bool mark_unknown_free = false;
};

/// How class evidence is accumulated (see MobilityMap for the rules).
struct FusionConfig {
  /// P(low, medium, high) before evidence (as config/map.yaml writes it, to 7 digits)
  std::array<double, 3> class_prior{{0.3333333, 0.3333334, 0.3333333}};
  /// Probabilities are floored here before the logarithm, so one overconfident estimate
  /// cannot veto a class for good.
  double prob_floor = 0.02;
  double proprio_weight = 1.0;  //!< weight of a proprioceptive estimate (the paper's ground truth)
  double visual_weight = 0.3;   //!< weight of one visual (BEV) frame's evidence
  double class_clamp = 7.0;     //!< nats a class may fall behind the best one (adaptivity, <= 7.9)
  double visual_clamp = 2.0;    //!< nats: visual evidence alone saturates here
  /// Multiplier of the visual weight on voxels the vehicle has already driven over: the
  /// proprioceptive estimate stays the reference unless many frames disagree.
  double visual_on_proprio_scale = 0.1;
  double visual_max_range = 8.0;     //!< m from the BEV frame origin; farther pixels are ignored
  double surface_search = 0.3;       //!< m up and down the column to look for the occupied ground voxel
  bool proprio_marks_ground = true;  //!< a driven-over voxel gets one occupancy hit (it bore the vehicle)
  int prune_tolerance = 2;           //!< evidence quanta (1/32 nat) within which children still merge
};

/// The vehicle's ground footprint in base_link: config/vehicle.yaml's length, width and wheel_radius
/// (test_config.cpp FootprintDefaultsAreTheVehicles checks that they agree).
struct FootprintConfig {
  double length = 1.30;       //!< m along x
  double width = 0.77;        //!< m along y
  double offset_x = 0.0;      //!< m, footprint centre ahead of base_link
  double base_height = 0.17;  //!< m, base_link above the ground (the simulator's axle height)
};

/// The 2D products (class grid, costmap).
struct GridConfig {
  double resolution = 0.25;  //!< m; >= the tree resolution (coarser cells average their columns)
  /// m, a cell centre of the lattice. The default is the simulator's ground-truth lattice
  /// (config/world.yaml: 0.25 m, a cell centred on the world origin), so that the grid
  /// compares cell by cell with terrain_class.png.
  double anchor_x = 0.0;
  double anchor_y = 0.0;                 //!< m
  std::array<int, 3> cost{{90, 40, 5}};  //!< cost of low, medium, high mobility (0-100)
  /// true: a cell costs the probability-weighted mean of the class costs; false: the cost of
  /// its most likely class.
  bool expected_cost = true;
};

/// Everything the core needs.
struct MapConfig {
  double resolution = 0.1;  //!< m, octree leaf size
  OccupancyConfig occupancy;
  FusionConfig fusion;
  FootprintConfig footprint;
  GridConfig grid;
};

}  // namespace ssma_map
