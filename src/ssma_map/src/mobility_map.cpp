#include "ssma_map/mobility_map.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "ssma_config/atomic_file.h"
#include "ssma_map/morton.h"
#include "tree_walk.h"

namespace ssma_map {

MobilityMap::MobilityMap(const MapConfig& config) : config_(config), tree_(makeTree(config.resolution)) {
  const FusionConfig& f = config_.fusion;
  rule_.class_clamp = static_cast<float>(std::min(f.class_clamp, static_cast<double>(kMaxEvidenceDeficit)));
  rule_.visual_clamp = static_cast<float>(f.visual_clamp);
  rule_.visual_on_proprio_scale = static_cast<float>(f.visual_on_proprio_scale);
  rule_.proprio_occupancy_log_odds =
      f.proprio_marks_ground ? static_cast<float>(octomap::logodds(config_.occupancy.prob_hit)) : 0.0f;
  for (int c = 0; c < 3; ++c) log_prior_[c] = std::log(f.class_prior[c]);
}

std::unique_ptr<MobilityOcTree> MobilityMap::makeTree(double resolution) const {
  auto tree = std::make_unique<MobilityOcTree>(resolution);
  configureTree(*tree);
  return tree;
}

void MobilityMap::configureTree(MobilityOcTree& tree) const {
  const OccupancyConfig& o = config_.occupancy;
  tree.setProbHit(o.prob_hit);
  tree.setProbMiss(o.prob_miss);
  tree.setClampingThresMin(o.clamp_min);
  tree.setClampingThresMax(o.clamp_max);
  tree.setEvidenceTolerance(static_cast<unsigned>(config_.fusion.prune_tolerance));
}

// ---------------------------------------------------------------- inputs

InsertStats MobilityMap::insertPointCloud(const float* xyz, size_t n, size_t stride,
                                          const Eigen::Isometry3d& cloud_to_map, const Eigen::Vector3d& origin) {
  return integrator_.insert(*tree_, xyz, n, stride, cloud_to_map.cast<float>(), origin.cast<float>(),
                            config_.occupancy.max_range, config_.occupancy.mark_unknown_free);
}

InsertStats MobilityMap::insertPointCloud(const std::vector<Eigen::Vector3f>& points, const Eigen::Vector3d& origin) {
  if (points.empty()) return InsertStats();
  return insertPointCloud(points[0].data(), points.size(), 3, Eigen::Isometry3d::Identity(), origin);
}

std::array<float, 3> MobilityMap::logRatio(const float* p, double weight) const {
  const double sum = static_cast<double>(p[0]) + p[1] + p[2];
  std::array<float, 3> out;
  for (int c = 0; c < 3; ++c) {
    const double q = std::max(p[c] / sum, config_.fusion.prob_floor);
    out[c] = static_cast<float>(weight * (std::log(q) - log_prior_[c]));
  }
  return out;
}

octomap::OcTreeKey MobilityMap::surfaceKey(double x, double y, double z) const {
  const octomap::OcTreeKey nominal = tree_->coordToKey(x, y, z);
  const int band = static_cast<int>(std::lround(config_.fusion.surface_search / tree_->getResolution()));
  for (int dz = band; dz >= -band; --dz) {
    const int kz = static_cast<int>(nominal[2]) + dz;
    if (kz < 0 || kz > 0xffff) continue;
    const octomap::OcTreeKey k(nominal[0], nominal[1], static_cast<octomap::key_type>(kz));
    const MobilityOcTreeNode* n = tree_->search(k);
    if (n && tree_->isNodeOccupied(n)) return k;
  }
  return nominal;
}

// Sorts by voxel, averages updates of the same voxel (one update per voxel and frame, so a
// BEV finer than the tree does not count a column several times) and applies them.
void MobilityMap::applyMerged(std::vector<EvidenceUpdate>& u) {
  std::sort(u.begin(), u.end(), [](const EvidenceUpdate& a, const EvidenceUpdate& b) { return a.code < b.code; });
  size_t out = 0;
  for (size_t i = 0; i < u.size();) {
    size_t j = i + 1;
    std::array<float, 3> sum = u[i].log_ratio;
    for (; j < u.size() && u[j].code == u[i].code; ++j)
      for (int c = 0; c < 3; ++c) sum[c] += u[j].log_ratio[c];
    for (float& s : sum) s /= static_cast<float>(j - i);
    u[out] = u[i];
    u[out].log_ratio = sum;
    ++out;
    i = j;
  }
  u.resize(out);
  tree_->applyEvidence(u, rule_);
}

size_t MobilityMap::addProprioceptive(const Eigen::Isometry3d& base, const std::array<float, 3>& probs) {
  return addProprioceptive(base, probs, config_.footprint, config_.fusion.proprio_weight);
}

size_t MobilityMap::addProprioceptive(const Eigen::Isometry3d& base, const std::array<float, 3>& probs,
                                      const FootprintConfig& fp, double weight) {
  const float sum = probs[0] + probs[1] + probs[2];
  if (!std::isfinite(sum) || !(sum > 0.0f) || !base.matrix().allFinite()) return 0;
  const Eigen::Matrix3d R = base.linear();
  const Eigen::Vector3d n = R.col(2);
  if (n.z() < 0.2) return 0;  // more than ~78 degrees of tilt: the footprint is not on the ground
  const Eigen::Vector3d centre = base * Eigen::Vector3d(fp.offset_x, 0.0, -fp.base_height);
  const double hl = 0.5 * fp.length, hw = 0.5 * fp.width;
  // The footprint's bounding box in map x, y, then every column whose centre projects into it.
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (double sx : {-1.0, 1.0}) {
    for (double sy : {-1.0, 1.0}) {
      const Eigen::Vector3d c = centre + sx * hl * R.col(0) + sy * hw * R.col(1);
      x0 = std::min(x0, c.x()), x1 = std::max(x1, c.x()), y0 = std::min(y0, c.y()), y1 = std::max(y1, c.y());
    }
  }
  octomap::OcTreeKey k0, k1;
  if (!tree_->coordToKeyChecked(x0, y0, centre.z(), k0) || !tree_->coordToKeyChecked(x1, y1, centre.z(), k1)) return 0;
  const std::array<float, 3> lr = logRatio(probs.data(), weight);
  std::vector<EvidenceUpdate> updates;
  for (unsigned ky = k0[1]; ky <= k1[1]; ++ky) {
    for (unsigned kx = k0[0]; kx <= k1[0]; ++kx) {
      const double x = tree_->keyToCoord(static_cast<octomap::key_type>(kx));
      const double y = tree_->keyToCoord(static_cast<octomap::key_type>(ky));
      // Height of the footprint plane at (x, y).
      const double z = centre.z() - (n.x() * (x - centre.x()) + n.y() * (y - centre.y())) / n.z();
      const Eigen::Vector3d local = R.transpose() * (Eigen::Vector3d(x, y, z) - centre);
      if (std::fabs(local.x()) > hl || std::fabs(local.y()) > hw) continue;
      updates.push_back({mortonCode(surfaceKey(x, y, z)), lr, kSourceProprio});
    }
  }
  applyMerged(updates);
  return updates.size();
}

size_t MobilityMap::addVisual(const Eigen::Isometry3d& bev, const BevGrid& g) {
  return addVisual(bev, g, config_.fusion.visual_weight, config_.fusion.visual_max_range);
}

size_t MobilityMap::addVisual(const Eigen::Isometry3d& bev, const BevGrid& g, double weight, double max_range) {
  if (!g.probs || g.rows <= 0 || g.cols <= 0 || !bev.matrix().allFinite()) return 0;
  const double max2 = max_range > 0.0 ? max_range * max_range : 1e300;
  std::vector<EvidenceUpdate> nominal;
  nominal.reserve(static_cast<size_t>(g.rows) * g.cols);
  for (int r = 0; r < g.rows; ++r) {
    const double xb = g.x_min + (g.rows - 1 - r + 0.5) * g.resolution;
    for (int c = 0; c < g.cols; ++c) {
      const size_t i = static_cast<size_t>(r) * g.cols + c;
      if (g.valid && !g.valid[i]) continue;
      const float* p = g.probs + 3 * i;
      const float sum = p[0] + p[1] + p[2];
      if (!std::isfinite(sum) || !(sum > 0.0f) || p[0] < 0 || p[1] < 0 || p[2] < 0) continue;
      const double yb = g.y_min + (g.cols - 1 - c + 0.5) * g.resolution;
      if (xb * xb + yb * yb > max2) continue;
      const Eigen::Vector3d m = bev * Eigen::Vector3d(xb, yb, g.ground_z);
      octomap::OcTreeKey k;
      if (!tree_->coordToKeyChecked(m.x(), m.y(), m.z(), k)) continue;
      nominal.push_back({mortonCode(k), logRatio(p, weight), kSourceVisual});
    }
  }
  // Average per voxel first, then look up the surface once per column.
  std::sort(nominal.begin(), nominal.end(),
            [](const EvidenceUpdate& a, const EvidenceUpdate& b) { return a.code < b.code; });
  std::vector<EvidenceUpdate> updates;
  for (size_t i = 0; i < nominal.size();) {
    size_t j = i + 1;
    std::array<float, 3> sum = nominal[i].log_ratio;
    for (; j < nominal.size() && nominal[j].code == nominal[i].code; ++j)
      for (int c = 0; c < 3; ++c) sum[c] += nominal[j].log_ratio[c];
    for (float& s : sum) s /= static_cast<float>(j - i);
    const octomap::OcTreeKey k = mortonKey(nominal[i].code);
    const octomap::OcTreeKey s = surfaceKey(tree_->keyToCoord(k[0]), tree_->keyToCoord(k[1]), tree_->keyToCoord(k[2]));
    updates.push_back({mortonCode(s), sum, kSourceVisual});
    i = j;
  }
  applyMerged(updates);
  return updates.size();
}

// ---------------------------------------------------------------- persistence

void MobilityMap::clear() {
  tree_->clear();
  grid_cache_valid_ = false;
}

bool MobilityMap::save(const std::string& base, std::string* error) const {
  const std::filesystem::path parent = std::filesystem::path(base).parent_path();
  std::error_code ec;
  if (!parent.empty()) std::filesystem::create_directories(parent, ec);
  if (ec) {
    if (error) *error = "cannot create " + parent.string() + ": " + ec.message();
    return false;
  }
  // Each file is replaced whole: a save killed between the two leaves a new .ot beside the
  // previous .bt, each complete.
  const auto write_ot = [&](std::ostream& s) { return tree_->writeMobilityTree(s); };
  const auto write_bt = [&](std::ostream& s) { return tree_->writeOccupancyBinary(s); };
  std::string why;
  if (!ssma_config::writeFileAtomically(base + ".ot", write_ot, &why) || !ssma_config::writeFileAtomically(base + ".bt", write_bt, &why)) {
    if (error) *error = why;
    return false;
  }
  return true;
}

bool MobilityMap::load(const std::string& path, std::string* error) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    if (error) *error = path + ": no such map file";
    return false;
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    if (error) *error = path + ": cannot open";
    return false;
  }
  std::string why;
  std::unique_ptr<MobilityOcTree> tree = MobilityOcTree::readMobilityTree(in, &why);
  if (!tree) {
    if (error) *error = path + ": " + why;
    return false;
  }
  if (std::fabs(tree->getResolution() - config_.resolution) > 1e-9) {
    if (error)
      *error = path + ": resolution " + std::to_string(tree->getResolution()) + " m differs from the configured " +
               std::to_string(config_.resolution) + " m";
    return false;
  }
  configureTree(*tree);
  tree_ = std::move(tree);
  grid_cache_valid_ = false;
  return true;
}

}  // namespace ssma_map
