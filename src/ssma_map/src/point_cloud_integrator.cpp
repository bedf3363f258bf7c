#include "ssma_map/point_cloud_integrator.h"

#include <cmath>
#include <limits>
#include <utility>

#include "ssma_map/morton.h"

namespace ssma_map {

// ---------------------------------------------------------------- CodeSet

CodeSet::CodeSet() : table_(size_t{1} << 12, kEmpty), shift_(64 - 12) {}

bool CodeSet::insert(uint64_t code) {
  if (2 * (items_.size() + 1) > table_.size()) grow();
  const size_t mask = table_.size() - 1;
  for (size_t i = slot(code);; i = (i + 1) & mask) {
    if (table_[i] == code) return false;
    if (table_[i] == kEmpty) {
      table_[i] = code;
      items_.push_back(code);
      used_slots_.push_back(static_cast<uint32_t>(i));
      return true;
    }
  }
}

bool CodeSet::contains(uint64_t code) const {
  const size_t mask = table_.size() - 1;
  for (size_t i = slot(code);; i = (i + 1) & mask) {
    if (table_[i] == code) return true;
    if (table_[i] == kEmpty) return false;
  }
}

void CodeSet::clear() {
  for (uint32_t i : used_slots_) table_[i] = kEmpty;
  items_.clear();
  used_slots_.clear();
}

void CodeSet::grow() {
  const std::vector<uint64_t> old = items_;
  table_.assign(table_.size() * 2, kEmpty);
  --shift_;
  items_.clear();
  used_slots_.clear();
  for (uint64_t c : old) insert(c);
}

// ---------------------------------------------------------------- LocalVoxelSet

bool LocalVoxelSet::reset(const octomap::OcTreeKey& c, int half, size_t max_bits) {
  for (uint32_t w : touched_) bits_[w] = 0;
  touched_.clear();
  const size_t side = 2 * static_cast<size_t>(half) + 1;
  if (side * side * side > max_bits) return false;
  side_ = static_cast<int>(side);
  x0_ = c[0] - half;
  y0_ = c[1] - half;
  z0_ = c[2] - half;
  const size_t words = (side * side * side + 63) / 64;
  if (bits_.size() < words) bits_.assign(words, 0);
  return true;
}

// ---------------------------------------------------------------- integrator

namespace {
constexpr uint64_t kDimMask = 0x249249249249ull;  // the x bits of a Morton code
}

// Amanatides & Woo voxel traversal, step for step the one of OcTreeBaseImpl::computeRayKeys
// (origin voxel included, end voxel excluded, stop once past the ray's length), but emitting
// each voxel into the scan's free set instead of a KeyRay.
void PointCloudIntegrator::traceRay(const MobilityOcTree& tree, const octomap::OcTreeKey& from,
                                    const Eigen::Vector3f& origin, const Eigen::Vector3f& end,
                                    const octomap::OcTreeKey& end_key) {
  if (from == end_key) return;
  // octomath's float arithmetic, as computeRayKeys has it, so that the rounding and hence the
  // voxels are the same.
  const octomap::point3d o(origin.x(), origin.y(), origin.z());
  octomap::point3d dir = octomap::point3d(end.x(), end.y(), end.z()) - o;
  const float length = static_cast<float>(dir.norm());
  dir /= length;
  const double res = tree.getResolution();
  int step[3];
  double t_max[3], t_delta[3];
  int key[3] = {from[0], from[1], from[2]};
  for (int i = 0; i < 3; ++i) {
    step[i] = dir(i) > 0.0 ? 1 : (dir(i) < 0.0 ? -1 : 0);
    if (step[i] != 0) {
      double border = tree.keyToCoord(from[i]);
      border += static_cast<float>(step[i] * res * 0.5);
      t_max[i] = (border - o(i)) / dir(i);
      t_delta[i] = res / std::fabs(dir(i));
    } else {
      t_max[i] = std::numeric_limits<double>::max();
      t_delta[i] = std::numeric_limits<double>::max();
    }
  }
  auto walk = [&](auto&& visit) {
    visit(-1);
    while (true) {
      const int dim = t_max[0] < t_max[1] ? (t_max[0] < t_max[2] ? 0 : 2) : (t_max[1] < t_max[2] ? 1 : 2);
      key[dim] += step[dim];
      t_max[dim] += t_delta[dim];
      if (key[0] == end_key[0] && key[1] == end_key[1] && key[2] == end_key[2]) return;
      if (std::min(std::min(t_max[0], t_max[1]), t_max[2]) > length) return;
      visit(dim);
    }
  };
  // The traversal never leaves the key box spanned by its two ends (plus one voxel of
  // rounding), so when both ends are inside the bitmap cube with that margin, the whole ray is.
  long bit = use_local_ ? local_.index(from[0], from[1], from[2], 1) : -1;
  if (bit >= 0 && local_.index(end_key[0], end_key[1], end_key[2], 1) >= 0) {
    const long bit_step[3] = {step[0] * local_.stride(0), step[1] * local_.stride(1), step[2] * local_.stride(2)};
    walk([&](int dim) {
      if (dim >= 0) bit += bit_step[dim];
      if (local_.testAndSet(bit))
        local_items_.push_back(spreadBits3(key[0]) | (spreadBits3(key[1]) << 1) | (spreadBits3(key[2]) << 2));
    });
    return;
  }
  // Slow path, for unbounded rays: hash every voxel (still through the bitmap where the voxel
  // is inside the cube, so that no voxel is listed twice).
  walk([&](int dim) {
    if (dim >= 0 && (key[dim] < 0 || key[dim] > 0xffff)) return;
    const uint64_t code = spreadBits3(key[0]) | (spreadBits3(key[1]) << 1) | (spreadBits3(key[2]) << 2);
    const long b = use_local_ ? local_.index(key[0], key[1], key[2], 0) : -1;
    if (b >= 0) {
      if (local_.testAndSet(b)) local_items_.push_back(code);
    } else if (!occupied_.contains(code)) {
      free_.insert(code);
    }
  });
}

InsertStats PointCloudIntegrator::insert(MobilityOcTree& tree, const float* xyz, size_t n, size_t stride,
                                         const Eigen::Isometry3f& to_map, const Eigen::Vector3f& origin_f,
                                         double max_range, bool mark_unknown_free) {
  InsertStats st;
  st.points = n;
  endpoints_.clear();
  occupied_.clear();
  free_.clear();
  octomap::OcTreeKey origin_key;
  const octomap::point3d o(origin_f.x(), origin_f.y(), origin_f.z());
  if (!origin_f.allFinite() || !tree.coordToKeyChecked(o, origin_key)) {
    st.out_of_bounds = n;
    return st;
  }
  local_items_.clear();
  // With a bounded range every traced voxel lies in a cube around the sensor: bitmap dedup.
  use_local_ =
      max_range > 0.0 && local_.reset(origin_key, static_cast<int>(std::ceil(max_range / tree.getResolution())) + 2);
  // 1. Discretise the endpoints into distinct voxels (insertPointCloud's discretize=true).
  for (size_t i = 0; i < n; ++i, xyz += stride) {
    const Eigen::Vector3f p_local(xyz[0], xyz[1], xyz[2]);
    if (!p_local.allFinite()) {
      ++st.dropped_nonfinite;
      continue;
    }
    const Eigen::Vector3f p = to_map * p_local;
    octomap::OcTreeKey k;
    if (!tree.coordToKeyChecked(octomap::point3d(p.x(), p.y(), p.z()), k)) {
      ++st.out_of_bounds;
      continue;
    }
    endpoints_.insert(mortonCode(k));
  }
  // 2. Sort the voxels into endpoints (occupied) and rays beyond max_range, which end at the
  // range without an endpoint; the range test and truncation use octomath as computeUpdate.
  rays_.clear();
  for (uint64_t code : endpoints_.items()) {
    const octomap::OcTreeKey k = mortonKey(code);
    const octomap::point3d c(static_cast<float>(tree.keyToCoord(k[0])), static_cast<float>(tree.keyToCoord(k[1])),
                             static_cast<float>(tree.keyToCoord(k[2])));
    if (max_range <= 0.0 || (c - o).norm() <= max_range) {
      occupied_.insert(code);
      // Marked in the bitmap before any ray runs: occupied wins over free within a scan.
      const long bit = use_local_ ? local_.index(k[0], k[1], k[2], 0) : -1;
      if (bit >= 0) local_.testAndSet(bit);
      rays_.push_back({Eigen::Vector3f(c.x(), c.y(), c.z()), k});
      continue;
    }
    ++st.truncated;
    const octomap::point3d end = o + (c - o).normalized() * static_cast<float>(max_range);
    octomap::OcTreeKey end_key;
    if (tree.coordToKeyChecked(end, end_key)) rays_.push_back({Eigen::Vector3f(end.x(), end.y(), end.z()), end_key});
  }
  // 3. One ray per distinct voxel (to its centre, as computeDiscreteUpdate).
  for (const Ray& r : rays_) traceRay(tree, origin_key, origin_f, r.end, r.end_key);
  // 4. Tag hits in bit 0 and walk the tree once in Morton order.
  updates_.clear();
  updates_.reserve(local_items_.size() + free_.items().size() + occupied_.items().size());
  for (uint64_t c : local_items_) updates_.push_back(c << 1);
  for (uint64_t c : free_.items()) updates_.push_back(c << 1);
  st.free_voxels = updates_.size();
  for (uint64_t c : occupied_.items()) updates_.push_back((c << 1) | 1u);
  st.endpoints = endpoints_.items().size();
  st.occupied_voxels = occupied_.items().size();
  radixSort(updates_, scratch_, 49);
  tree.applyOccupancy(updates_, mark_unknown_free);
  return st;
}

}  // namespace ssma_map
