// The 2D products and statistics of MobilityMap (mobility_map.h).
#include <algorithm>
#include <cmath>

#include "ssma_map/mobility_map.h"
#include "tree_walk.h"

namespace ssma_map {

using detail::forEachLeaf;

namespace {
// Index of the cell containing `v` on a lattice of cell centres origin + i * r. The small bias
// makes a value on a cell border land in the same cell on every platform.
long cellIndex(double v, double origin, double r) {
  return static_cast<long>(std::floor((v - origin) / r + 0.5 + 1e-9));
}
// A grid of `spec` with every cell unexplored.
ClassGrid unexploredGrid(const GridSpec& spec) {
  ClassGrid g;
  g.spec = spec;
  g.classes.assign(spec.size(), -1);
  g.explored.assign(spec.size(), 0);
  g.sources.assign(spec.size(), 0);
  g.probabilities.assign(3 * spec.size(), 0.0f);
  return g;
}

}  // namespace

GridSpec MobilityMap::exploredGridSpec() const {
  const ColumnBox& e = tree_->evidenceExtent();
  GridSpec s;
  s.resolution = config_.grid.resolution;
  if (e.empty()) return s;
  const double r = s.resolution, ax = config_.grid.anchor_x, ay = config_.grid.anchor_y;
  auto cell = [&](unsigned key, double anchor) {
    return cellIndex(tree_->keyToCoord(static_cast<octomap::key_type>(key)), anchor, r);
  };
  const long c0 = cell(e.x0, ax), c1 = cell(e.x1, ax), r0 = cell(e.y0, ay), r1 = cell(e.y1, ay);
  s.origin_x = ax + c0 * r;
  s.origin_y = ay + r0 * r;
  s.width = static_cast<int>(c1 - c0 + 1);
  s.height = static_cast<int>(r1 - r0 + 1);
  return s;
}

ClassGrid MobilityMap::classGrid(const GridSpec& spec) const {
  ClassGrid g = unexploredGrid(spec);
  if (spec.size() > 0) classCells(g, 0, 0, spec.width - 1, spec.height - 1);
  return g;
}

void MobilityMap::classCells(ClassGrid& g, int cc0, int cr0, int cc1, int cr1) const {
  const GridSpec& spec = g.spec;
  const double r = spec.resolution;
  for (int row = cr0; row <= cr1; ++row) {
    for (int c = cc0; c <= cc1; ++c) {
      const size_t j = static_cast<size_t>(row) * spec.width + c;
      g.classes[j] = -1, g.explored[j] = 0, g.sources[j] = 0;
      std::fill_n(&g.probabilities[3 * j], 3, 0.0f);
    }
  }
  // Tree columns around the cells, one more on each side: which cell a column belongs to is
  // decided by its centre below, the same test for a part of the grid as for all of it.
  octomap::OcTreeKey k0, k1;
  const double xa = spec.origin_x + (cc0 - 0.5) * r, xb = spec.origin_x + (cc1 + 0.5) * r;
  const double ya = spec.origin_y + (cr0 - 0.5) * r, yb = spec.origin_y + (cr1 + 0.5) * r;
  const double lim = tree_->getResolution() * 32767.0;
  k0 = tree_->coordToKey(std::clamp(xa, -lim, lim), std::clamp(ya, -lim, lim), 0.0);
  k1 = tree_->coordToKey(std::clamp(xb, -lim, lim), std::clamp(yb, -lim, lim), 0.0);
  for (int i = 0; i < 2; ++i) {
    k0[i] = static_cast<octomap::key_type>(std::max(1, k0[i] - 1));
    k1[i] = static_cast<octomap::key_type>(std::min(0xfffe, k1[i] + 1));
  }
  ColumnBox box;
  box.add(k0[0], k0[1], 1);
  box.add(k1[0], k1[1], 1);
  const unsigned nx = static_cast<unsigned>(k1[0] - k0[0] + 1), ny = static_cast<unsigned>(k1[1] - k0[1] + 1);
  // 1. Sum the evidence of each column's voxels (a pruned voxel counts once per voxel layer).
  std::vector<float> col(3 * static_cast<size_t>(nx) * ny, 0.0f);
  std::vector<uint8_t> col_src(static_cast<size_t>(nx) * ny, 0);
  const auto add = [&](const MobilityOcTreeNode* n, const octomap::OcTreeKey& k, unsigned size) {
    const std::array<float, 3> e = n->evidence();
    const unsigned xs = std::max<unsigned>(k[0], k0[0]), xe = std::min<unsigned>(k[0] + size, k1[0] + 1u);
    const unsigned ys = std::max<unsigned>(k[1], k0[1]), ye = std::min<unsigned>(k[1] + size, k1[1] + 1u);
    for (unsigned y = ys; y < ye; ++y) {
      for (unsigned x = xs; x < xe; ++x) {
        const size_t i = static_cast<size_t>(y - k0[1]) * nx + (x - k0[0]);
        for (int c = 0; c < 3; ++c) col[3 * i + c] += static_cast<float>(size) * e[c];
        col_src[i] |= n->sources();
      }
    }
  };
  forEachLeaf(*tree_, true, add, box);
  // 2. Average the columns of each cell, add the prior, normalise.
  const int w = cc1 - cc0 + 1;
  const size_t cells = static_cast<size_t>(w) * (cr1 - cr0 + 1);
  std::vector<double> cell(3 * cells, 0.0);
  std::vector<int> count(cells, 0);
  std::vector<uint8_t> sources(cells, 0);
  for (unsigned y = 0; y < ny; ++y) {
    const double cy = tree_->keyToCoord(static_cast<octomap::key_type>(k0[1] + y));
    const long row = cellIndex(cy, spec.origin_y, r);
    if (row < cr0 || row > cr1) continue;
    for (unsigned x = 0; x < nx; ++x) {
      const size_t i = static_cast<size_t>(y) * nx + x;
      if (!col_src[i]) continue;
      const double cx = tree_->keyToCoord(static_cast<octomap::key_type>(k0[0] + x));
      const long c = cellIndex(cx, spec.origin_x, r);
      if (c < cc0 || c > cc1) continue;
      const size_t j = static_cast<size_t>(row - cr0) * w + (c - cc0);
      for (int k = 0; k < 3; ++k) cell[3 * j + k] += col[3 * i + k];
      ++count[j];
      sources[j] |= col_src[i];
    }
  }
  for (size_t j = 0; j < cells; ++j) {
    if (!count[j]) continue;
    double s[3], best = -1e300;
    int arg = 0;
    for (int c = 0; c < 3; ++c) {
      s[c] = log_prior_[c] + cell[3 * j + c] / count[j];
      if (s[c] > best) best = s[c], arg = c;
    }
    double z = 0.0;
    for (double& v : s) z += (v = std::exp(v - best));
    const size_t out = static_cast<size_t>(cr0 + j / w) * spec.width + (cc0 + j % w);
    for (int c = 0; c < 3; ++c) g.probabilities[3 * out + c] = static_cast<float>(s[c] / z);
    g.classes[out] = static_cast<int8_t>(arg);
    g.explored[out] = 1;
    g.sources[out] = sources[j];
  }
}

const ClassGrid& MobilityMap::exploredClassGrid() {
  const ColumnBox changed = tree_->takeEvidenceChanges();
  const GridSpec spec = exploredGridSpec();
  if (!grid_cache_valid_) {
    grid_cache_ = classGrid(spec);
    grid_cache_valid_ = true;
    return grid_cache_;
  }
  if (!spec.sameAs(grid_cache_.spec)) {
    // The explored extent grew (it never shrinks before a clear): move the cells over, the same
    // lattice, and leave the new ones unexplored until the changes below fill them.
    ClassGrid g = unexploredGrid(spec);
    const GridSpec& o = grid_cache_.spec;
    const long dc = std::lround((o.origin_x - spec.origin_x) / spec.resolution);
    const long dr = std::lround((o.origin_y - spec.origin_y) / spec.resolution);
    for (int row = 0; row < o.height; ++row) {
      const long nr = row + dr;
      if (nr < 0 || nr >= spec.height) continue;
      for (int c = 0; c < o.width; ++c) {
        const long nc = c + dc;
        if (nc < 0 || nc >= spec.width) continue;
        const size_t from = static_cast<size_t>(row) * o.width + c, to = static_cast<size_t>(nr) * spec.width + nc;
        g.classes[to] = grid_cache_.classes[from];
        g.explored[to] = grid_cache_.explored[from];
        g.sources[to] = grid_cache_.sources[from];
        std::copy_n(&grid_cache_.probabilities[3 * from], 3, &g.probabilities[3 * to]);
      }
    }
    grid_cache_ = std::move(g);
  }
  if (changed.empty() || spec.size() == 0) return grid_cache_;
  // The cells whose columns changed, clamped to the grid.
  const double r = spec.resolution;
  const auto cell = [&](unsigned key, double origin, int n) {
    const long i = cellIndex(tree_->keyToCoord(static_cast<octomap::key_type>(key)), origin, r);
    return static_cast<int>(std::clamp<long>(i, 0, n - 1));
  };
  classCells(grid_cache_, cell(changed.x0, spec.origin_x, spec.width), cell(changed.y0, spec.origin_y, spec.height),
             cell(changed.x1, spec.origin_x, spec.width), cell(changed.y1, spec.origin_y, spec.height));
  return grid_cache_;
}

std::vector<int8_t> MobilityMap::costGrid(const ClassGrid& g) const {
  return ssma_map::costGrid(g, config_.grid.cost, config_.grid.expected_cost);
}

std::vector<ClassVoxel> MobilityMap::classVoxels() const {
  std::vector<ClassVoxel> out;
  const double res = tree_->getResolution();
  forEachLeaf(*tree_, true, [&](const MobilityOcTreeNode* n, const octomap::OcTreeKey& k, unsigned size) {
    const auto& d = n->deficits();
    const int label = static_cast<int>(std::min_element(d.begin(), d.end()) - d.begin());
    // Voxel centre: the min-corner voxel's centre plus half the node's extent minus half a voxel.
    const double off = 0.5 * (size - 1) * res;
    const Eigen::Vector3d c(tree_->keyToCoord(k[0]) + off, tree_->keyToCoord(k[1]) + off,
                            tree_->keyToCoord(k[2]) + off);
    out.push_back({c, size * res, label});
  });
  return out;
}

MapStats MobilityMap::stats() const {
  MapStats st;
  st.nodes = tree_->size();
  st.memory_bytes = tree_->memoryUsage();
  if (!tree_->getRoot()) return st;
  unsigned kx0 = 0xffff, ky0 = 0xffff, kx1 = 0, ky1 = 0;
  forEachLeaf(*tree_, false, [&](const MobilityOcTreeNode*, const octomap::OcTreeKey& k, unsigned size) {
    kx0 = std::min<unsigned>(kx0, k[0]), ky0 = std::min<unsigned>(ky0, k[1]);
    kx1 = std::max<unsigned>(kx1, k[0] + size - 1), ky1 = std::max<unsigned>(ky1, k[1] + size - 1);
  });
  detail::ColumnSet mapped(kx0, ky0, kx1 - kx0 + 1, ky1 - ky0 + 1), explored(kx0, ky0, kx1 - kx0 + 1, ky1 - ky0 + 1);
  forEachLeaf(*tree_, false, [&](const MobilityOcTreeNode* n, const octomap::OcTreeKey& k, unsigned size) {
    mapped.add(k[0], k[1], size);
    if (n->hasEvidence()) explored.add(k[0], k[1], size);
  });
  const double cell = tree_->getResolution() * tree_->getResolution();
  st.mapped_area_m2 = mapped.count() * cell;
  st.explored_area_m2 = explored.count() * cell;
  return st;
}

}  // namespace ssma_map
