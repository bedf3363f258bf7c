// Private helpers of the map core: leaf traversal and a column bitmap.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "ssma_map/mobility_octree.h"

namespace ssma_map {
namespace detail {

constexpr unsigned kTreeDepth = 16;

// Calls f(node, min_key, size_in_voxels) for every leaf that overlaps the columns of `box`, in
// depth-first child order (restricting the box skips subtrees, it does not reorder the rest);
// with evidence_only, subtrees without class evidence are skipped (inner nodes carry the union
// of their children's sources, see MobilityOcTreeNode::updateOccupancyChildren).
template <class F>
void forEachLeaf(const MobilityOcTree& tree, const MobilityOcTreeNode* node, unsigned depth,
                 const octomap::OcTreeKey& min_key, bool evidence_only, const ColumnBox& box, F& f) {
  if (evidence_only && !node->hasEvidence()) return;
  const unsigned size = 1u << (kTreeDepth - depth);
  if (min_key[0] > box.x1 || min_key[0] + size - 1 < box.x0 || min_key[1] > box.y1 || min_key[1] + size - 1 < box.y0)
    return;
  if (!tree.nodeHasChildren(node)) {
    f(node, min_key, size);
    return;
  }
  const unsigned half = size / 2;
  for (unsigned i = 0; i < 8; ++i) {
    if (!tree.nodeChildExists(node, i)) continue;
    octomap::OcTreeKey k = min_key;
    k[0] += (i & 1) ? half : 0;
    k[1] += (i & 2) ? half : 0;
    k[2] += (i & 4) ? half : 0;
    forEachLeaf(tree, tree.getNodeChild(node, i), depth + 1, k, evidence_only, box, f);
  }
}

// Every column's leaves.
inline ColumnBox allColumns() {
  ColumnBox b;
  b.add(0, 0, 1u << kTreeDepth);
  return b;
}

template <class F>
void forEachLeaf(const MobilityOcTree& tree, bool evidence_only, F f, const ColumnBox& box = allColumns()) {
  if (tree.getRoot()) forEachLeaf(tree, tree.getRoot(), 0, octomap::OcTreeKey(0, 0, 0), evidence_only, box, f);
}

// Marks (x, y) key columns in a bitmap over the tree's extent and counts them.
class ColumnSet {
 public:
  ColumnSet(unsigned kx0, unsigned ky0, unsigned nx, unsigned ny)
      : kx0_(kx0), ky0_(ky0), nx_(nx), ny_(ny), bits_((static_cast<size_t>(nx) * ny + 63) / 64, 0) {}
  void add(unsigned kx, unsigned ky, unsigned size) {
    for (unsigned y = std::max(ky, ky0_); y < std::min(ky + size, ky0_ + ny_); ++y) {
      for (unsigned x = std::max(kx, kx0_); x < std::min(kx + size, kx0_ + nx_); ++x) {
        const size_t i = static_cast<size_t>(y - ky0_) * nx_ + (x - kx0_);
        const uint64_t m = 1ull << (i & 63);
        if (!(bits_[i >> 6] & m)) ++count_;
        bits_[i >> 6] |= m;
      }
    }
  }
  size_t count() const { return count_; }

 private:
  unsigned kx0_, ky0_, nx_, ny_;
  std::vector<uint64_t> bits_;
  size_t count_ = 0;
};

}  // namespace detail
}  // namespace ssma_map
