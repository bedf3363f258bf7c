#include "ground_plane.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

namespace ssma_vo::detail {

namespace {

/// Least-squares plane through `pts` (indices `idx`): normal oriented like `down`.
bool refit(const std::vector<Eigen::Vector3d>& pts, const std::vector<int>& idx, const Eigen::Vector3d& down,
           Eigen::Vector3d* n, double* h) {
  if (idx.size() < 3) return false;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int i : idx) mean += pts[i];
  mean /= static_cast<double>(idx.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i : idx) cov += (pts[i] - mean) * (pts[i] - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d normal = eig.eigenvectors().col(0);
  if (normal.dot(down) < 0) normal = -normal;
  *n = normal;
  *h = normal.dot(mean);
  return *h > 0;
}

}  // namespace

GroundPlane fitGroundPlane(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& nominal_down,
                           double max_depth, double max_tilt_deg, double inlier_distance, int min_points) {
  GroundPlane out;
  std::vector<int> candidates;
  for (int i = 0; i < static_cast<int>(points.size()); ++i) {
    const Eigen::Vector3d& p = points[i];
    if (p.z() <= 0 || p.z() > max_depth) continue;
    // Below the camera by at least a quarter of the nominal slope of the view: trees and
    // rocks near the horizon line are not ground candidates.
    if (nominal_down.dot(p.normalized()) < 0.05) continue;
    candidates.push_back(i);
  }
  if (static_cast<int>(candidates.size()) < min_points) return out;
  const double cos_tilt = std::cos(max_tilt_deg * M_PI / 180.0);
  std::mt19937 rng(12345);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(candidates.size()) - 1);
  std::vector<int> best;
  const int iterations = 120;
  for (int it = 0; it < iterations; ++it) {
    const Eigen::Vector3d& a = points[candidates[pick(rng)]];
    const Eigen::Vector3d& b = points[candidates[pick(rng)]];
    const Eigen::Vector3d& c = points[candidates[pick(rng)]];
    Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.norm() < 1e-9) continue;
    n.normalize();
    if (n.dot(nominal_down) < 0) n = -n;
    if (n.dot(nominal_down) < cos_tilt) continue;
    const double h = n.dot(a);
    if (h <= 0) continue;
    std::vector<int> in;
    for (int i : candidates)
      if (std::abs(n.dot(points[i]) - h) < inlier_distance) in.push_back(i);
    if (in.size() > best.size()) best.swap(in);
  }
  if (static_cast<int>(best.size()) < min_points) return out;
  Eigen::Vector3d n;
  double h;
  if (!refit(points, best, nominal_down, &n, &h) || n.dot(nominal_down) < cos_tilt) return out;
  // Inliers of the refined plane, and once more the plane through them.
  std::vector<int> in;
  for (int i : candidates)
    if (std::abs(n.dot(points[i]) - h) < inlier_distance) in.push_back(i);
  if (static_cast<int>(in.size()) < min_points || !refit(points, in, nominal_down, &n, &h)) return out;
  out.ok = true;
  out.down = n;
  out.height = h;
  out.inliers = in;
  return out;
}

}  // namespace ssma_vo::detail
