// Inserts point clouds into a MobilityOcTree with OctoMap's ray model (free space along each
// ray, the endpoint occupied, occupied winning over free within one scan, rays beyond the
// maximum range free up to that range only), about an order of magnitude faster than
// OccupancyOcTreeBase::insertPointCloud on one core: endpoints are discretised first
// (as insertPointCloud(..., discretize=true)), rays are traced straight into Morton codes,
// duplicates are removed in a flat hash set, and the tree is walked once per scan in
// Morton order (MobilityOcTree::applyOccupancy) instead of once per voxel from the root.
#pragma once

#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "ssma_map/mobility_octree.h"

namespace ssma_map {

/// An open-addressing set of Morton codes that remembers insertion order; clear() costs
/// the number of items, not the capacity, so it can be reused scan after scan.
class CodeSet {
 public:
  CodeSet();
  /// Inserts `code`; true when it was not there yet.
  bool insert(uint64_t code);
  /// Whether `code` is in the set.
  bool contains(uint64_t code) const;
  /// The codes in insertion order.
  const std::vector<uint64_t>& items() const { return items_; }
  /// Empties the set, keeping its capacity.
  void clear();

 private:
  static constexpr uint64_t kEmpty = ~0ull;
  size_t slot(uint64_t code) const { return static_cast<size_t>((code * 0x9E3779B97F4A7C15ull) >> shift_); }
  void grow();
  std::vector<uint64_t> table_;
  std::vector<uint64_t> items_;
  std::vector<uint32_t> used_slots_;
  unsigned shift_;
};

/// A bit per voxel of a cube of keys around the sensor: with a bounded ray length this
/// replaces hashing every ray step by one bit test, and Morton codes are computed only
/// for the voxels seen first.
class LocalVoxelSet {
 public:
  /// Centres the cube on `centre` with `half` voxels each side and empties it; false (and
  /// unusable) when the cube would exceed `max_bits`.
  bool reset(const octomap::OcTreeKey& centre, int half, size_t max_bits = size_t{1} << 27);
  /// Bit index of key (x, y, z), or -1 unless it is at least `margin` voxels inside the cube.
  long index(int x, int y, int z, int margin) const {
    const int lx = x - x0_, ly = y - y0_, lz = z - z0_;
    const int hi = side_ - margin;
    if (lx < margin || ly < margin || lz < margin || lx >= hi || ly >= hi || lz >= hi) return -1;
    return (static_cast<long>(lz) * side_ + ly) * side_ + lx;
  }
  /// Index offset of one step along axis `dim`.
  long stride(int dim) const { return dim == 0 ? 1 : (dim == 1 ? side_ : static_cast<long>(side_) * side_); }
  /// Sets bit `i`; true when it was clear.
  bool testAndSet(long i) {
    uint64_t& w = bits_[static_cast<size_t>(i) >> 6];
    const uint64_t m = 1ull << (i & 63);
    if (w & m) return false;
    if (!w) touched_.push_back(static_cast<uint32_t>(static_cast<size_t>(i) >> 6));
    w |= m;
    return true;
  }

 private:
  std::vector<uint64_t> bits_;
  std::vector<uint32_t> touched_;
  int x0_ = 0, y0_ = 0, z0_ = 0, side_ = 0;
};

/// Counts of one insertion.
struct InsertStats {
  size_t points = 0;             //!< points given
  size_t dropped_nonfinite = 0;  //!< NaN or infinite coordinates, dropped
  size_t out_of_bounds = 0;      //!< outside the octree's key range, dropped
  size_t truncated = 0;          //!< endpoint voxels beyond max_range: free space up to the range only
  size_t endpoints = 0;          //!< distinct endpoint voxels after discretisation
  size_t free_voxels = 0;        //!< distinct voxels a ray passed (updated as free where they exist)
  size_t occupied_voxels = 0;    //!< distinct voxels updated as occupied
};

/// Reusable scratch space for point-cloud insertion (one per map; not thread-safe).
class PointCloudIntegrator {
 public:
  /// Inserts `n` points whose x, y, z floats start every `stride` floats at `xyz`, given in a
  /// frame that `to_map` maps into the tree's frame; rays start at `origin` (tree frame).
  /// `max_range` <= 0 means unlimited. `mark_unknown_free`: true is OctoMap's model (rays
  /// create free voxels in unknown space); false: rays only lower the occupancy of voxels the
  /// tree already holds, so unknown space stays unknown (see OccupancyConfig).
  InsertStats insert(MobilityOcTree& tree, const float* xyz, size_t n, size_t stride, const Eigen::Isometry3f& to_map,
                     const Eigen::Vector3f& origin, double max_range, bool mark_unknown_free = true);

 private:
  void traceRay(const MobilityOcTree& tree, const octomap::OcTreeKey& from, const Eigen::Vector3f& origin,
                const Eigen::Vector3f& end, const octomap::OcTreeKey& end_key);

  struct Ray {
    Eigen::Vector3f end;
    octomap::OcTreeKey end_key;
  };
  CodeSet endpoints_, occupied_, free_;
  std::vector<Ray> rays_;
  LocalVoxelSet local_;
  bool use_local_ = false;
  std::vector<uint64_t> local_items_, updates_, scratch_;
};

}  // namespace ssma_map
