// The planner's map: a fixed 2D lattice (the world, say 100 m x 100 m at 0.25 m) holding the
// mobility cost of each cell (pasted from /mobility/costmap as it grows), the obstacle cells
// and, where known, the ground height; and what the planners read from them: the distance to
// the nearest lethal cell, the extra cost per metre and the mobility class of every cell.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "ssma_planner/planner_config.h"

namespace ssma_planner {

/// A 2D lattice in the map frame, nav_msgs/OccupancyGrid's layout: cell (col, row) covers
/// [origin_x + col r, origin_x + (col + 1) r) x [...y...], row-major, row 0 at the smallest y.
struct GridGeometry {
  double resolution = 0.25;  //!< m
  double origin_x = 0.0;     //!< m, lower corner of cell (0, 0)
  double origin_y = 0.0;
  int width = 0;             //!< cells along x
  int height = 0;            //!< cells along y

  size_t size() const { return static_cast<size_t>(width) * static_cast<size_t>(height); }
  /// The cell holding (x, y); false (and untouched outputs) outside the grid or for NaN.
  bool cellOf(double x, double y, int* col, int* row) const;
  double centreX(int col) const { return origin_x + (col + 0.5) * resolution; }
  double centreY(int row) const { return origin_y + (row + 0.5) * resolution; }
  bool contains(double x, double y) const;
};

/// Layers and their derived products. Outside the lattice is lethal (the world's edge).
class PlanningMap {
 public:
  PlanningMap(const GridGeometry& geometry, const CostParams& cost, const VehicleParams& vehicle,
              const TiltConfig& tilt, bool slope_obstacles = true);

  const GridGeometry& geometry() const { return geo_; }
  const CostParams& costParams() const { return cost_params_; }

  /// Pastes `cost` (0-100, -1 unexplored) laid out on `window` (same resolution, its origin
  /// on this lattice's cells to within 1 % of a cell, else std::invalid_argument); cells of
  /// the window outside this lattice are ignored. Values above 100 read as 100.
  void pasteCosts(const GridGeometry& window, const std::vector<int8_t>& cost);
  /// Every cell unexplored again.
  void clearCosts();
  /// The costs are `cost` in `window` and unknown elsewhere (a costmap that holds the whole
  /// explored area; an empty window: all unknown). std::invalid_argument, and nothing changes,
  /// when the window does not fit the lattice.
  void replaceCosts(const GridGeometry& window, const std::vector<int8_t>& cost);
  /// The obstacle mask (1 lethal), laid out like pasteCosts' window (replaces what was there).
  void pasteObstacles(const GridGeometry& window, const std::vector<uint8_t>& obstacle);
  /// One obstacle cell (x, y in m) more.
  void markObstacle(double x, double y);
  /// Ground found too steep or soft while driving, at (x, y): lethal until cleared (clearMarks,
  /// clearMarksNear: planner_node at a new goal).
  void markSteep(double x, double y);
  void clearMarks();
  /// Clears the marks within `radius` m of (x, y) only.
  void clearMarksNear(double x, double y, double radius);
  int markedCells() const { return marked_cells_; }
  /// Ground heights (m, NaN unknown) laid out like pasteCosts' window.
  void pasteHeights(const GridGeometry& window, const std::vector<float>& height);
  /// Recomputes the derived products after the pastes; call before planning.
  void rebuild();

  // Per cell (index row * width + col), after rebuild().
  int8_t cost(size_t i) const { return cost_[i]; }
  bool obstacle(size_t i) const { return obstacle_[i] != 0; }
  /// An obstacle, ground steeper than its class allows (slope_obstacles) or marked steep.
  bool lethal(size_t i) const { return lethal_[i] != 0; }
  /// m from the cell's centre to the nearest lethal cell's edge (up to the lattice's size).
  float clearance(size_t i) const { return clearance_[i]; }
  /// Extra cost per metre of the vehicle centred on the cell (CostParams weight x
  /// (cost/100)^exponent of the worst cell under its wheels: the most within the wheels'
  /// radius of the centre; 0 with use_mobility off).
  float penalty(size_t i) const { return penalty_[i]; }
  /// Mobility class the vehicle model assumes for the vehicle centred on the cell: the worst
  /// under its wheels (the same radius).
  int mobilityClass(size_t i) const { return class_[i]; }
  /// Ground slope in rad (NaN unknown).
  float slope(size_t i) const { return slope_[i]; }

  // At a point (the cell holding it); outside the lattice: clearance 0, penalty of the
  // unexplored, class unknown_class, slope NaN.
  double clearanceAt(double x, double y) const;
  double penaltyAt(double x, double y) const;
  int classAt(double x, double y) const;
  double heightAt(double x, double y) const;  //!< bilinear where known; NaN unknown or outside
  /// Whether the cell holding (x, y) has a cost, its own or filled (CostParams::unknown_fill).
  bool exploredAt(double x, double y) const;

  int obstacleCells() const { return obstacle_cells_; }
  int steepCells() const { return steep_cells_; }
  /// The class of a cost (nearest class cost); -1 (unexplored) gives unknown_class.
  int classOfCost(int cost) const;
  /// The extra cost per metre of a cost (CostParams).
  float penaltyOfCost(int cost) const;

 private:
  /// cost_ with unexplored cells within CostParams::unknown_fill of explored ones given the
  /// nearest one's cost.
  std::vector<int8_t> filledCosts() const;
  template <typename T>
  void paste(const GridGeometry& window, const std::vector<T>& src, std::vector<T>* dst, const char* what);

  GridGeometry geo_;
  CostParams cost_params_;
  VehicleParams vehicle_;
  TiltConfig tilt_;
  bool slope_obstacles_;
  std::array<double, 3> steepest_{};  //!< rad per class
  /// classOfCost and penaltyOfCost of every cost a cell holds (index 0: unexplored, 1 + c: cost c
  /// in 0..100), computed once: rebuild prices 160 000 cells at the costmap's rate.
  std::array<int8_t, 102> class_of_cost_{};
  std::array<float, 102> penalty_of_cost_{};
  std::vector<int8_t> cost_;
  std::vector<uint8_t> obstacle_;
  std::vector<uint8_t> marks_;
  std::vector<float> height_;
  std::vector<uint8_t> lethal_;
  std::vector<float> clearance_;
  std::vector<float> penalty_;
  std::vector<int8_t> filled_;
  std::vector<int8_t> class_;
  std::vector<float> slope_;
  int obstacle_cells_ = 0;
  int steep_cells_ = 0;
  int marked_cells_ = 0;
};

}  // namespace ssma_planner
