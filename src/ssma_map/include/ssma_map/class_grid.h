// The 2D products of the mobility map: a class grid (with probabilities, the sources and an
// explored mask) and a costmap, in the `map` frame, and their export in the layout of the
// simulator's ground truth (ssma_sim/ground_truth_io.h) so that Table 3 is a per-cell
// comparison.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace ssma_map {

/// Geometry of a 2D grid. Cell (col, row) is centred at (origin_x + col * resolution,
/// origin_y + row * resolution): the ground truth's convention (its origin is a cell
/// centre); nav_msgs/OccupancyGrid's origin is that centre minus half a cell.
struct GridSpec {
  double resolution = 0.1;  //!< m
  double origin_x = 0.0;    //!< m, centre of cell (0, 0)
  double origin_y = 0.0;    //!< m
  int width = 0;            //!< cells along x
  int height = 0;           //!< cells along y

  /// Number of cells.
  size_t size() const { return static_cast<size_t>(width) * static_cast<size_t>(height); }
  /// Whether both grids have the same geometry.
  bool sameAs(const GridSpec& o) const;
};

/// Class grid; row-major with row 0 at the smallest y (OccupancyGrid order).
struct ClassGrid {
  GridSpec spec;
  std::vector<int8_t> classes;       //!< 0 low, 1 medium, 2 high; -1 unexplored
  std::vector<uint8_t> explored;     //!< 1 where some class evidence exists
  std::vector<uint8_t> sources;      //!< EvidenceSource bits (1 visual, 2 proprioceptive)
  std::vector<float> probabilities;  //!< 3 per cell: P(low), P(medium), P(high); 0 when unexplored
};

/// Costs 0-100 per cell (-1 unexplored) from a class grid: the probability-weighted mean of
/// `class_cost` when `expected` is true, else the cost of the most likely class.
std::vector<int8_t> costGrid(const ClassGrid& grid, const std::array<int, 3>& class_cost, bool expected);

/// Writes into `dir` (created if missing), each file atomically (ssma_config/atomic_file.h):
///   <prefix>_class.png       8-bit class id (0, 1, 2; 255 unexplored)
///   <prefix>_explored.png    8-bit, 255 explored, 0 not
///   <prefix>_sources.png     8-bit EvidenceSource bits
///   <prefix>_class_color.png red low, yellow medium, green high, black unexplored
///   <prefix>_probs.npy       float32 array (height, width, 3), the PNGs' row order
///   <prefix>.yaml            origin, resolution, size, legends
/// Image row 0 is the largest y, as in ssma_sim's ground truth, so the files compare cell by
/// cell with terrain_class.png when the GridSpec matches the world's. Throws
/// std::runtime_error naming the file that could not be written.
void saveClassGrid(const ClassGrid& grid, const std::string& dir, const std::string& prefix = "mobility");

}  // namespace ssma_map
