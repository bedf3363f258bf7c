// Two-view geometry: initialisation from the essential matrix, and triangulation. Internal.
#pragma once

#include <Eigen/Geometry>
#include <vector>

#include "ssma_vo/camera.h"

namespace ssma_vo::detail {

/// Result of initialise(): the second camera in the first's frame (unit baseline) and the
/// points triangulated, in the first camera's frame.
struct TwoViewResult {
  bool ok = false;
  Eigen::Isometry3d first_to_second = Eigen::Isometry3d::Identity();  //!< pose of camera 2 in camera 1
  std::vector<int> index;                 //!< into the input correspondences
  std::vector<Eigen::Vector3d> points;    //!< in camera 1
  double median_parallax_deg = 0;
  int inliers = 0;
};

/// Essential matrix (5-point RANSAC) between undistorted pixels `uv1`, `uv2`, the relative
/// pose, and the points whose rays meet at min_parallax_deg or more in front of both
/// cameras with reprojection errors under 2 * ransac_px.
TwoViewResult initialise(const std::vector<Eigen::Vector2d>& uv1, const std::vector<Eigen::Vector2d>& uv2,
                         const PinholeCamera& camera, double ransac_px, double min_parallax_deg);

/// Linear triangulation of one point seen at undistorted pixels `uv_a`, `uv_b` by cameras
/// with poses `odom_to_a`, `odom_to_b`; false when the rays are closer to parallel than
/// `min_parallax_deg`, the point is behind a camera or a reprojection error exceeds `max_px`.
/// `parallax_deg`, when given, gets the rays' angle.
bool triangulate(const Eigen::Isometry3d& odom_to_a, const Eigen::Isometry3d& odom_to_b, const Eigen::Vector2d& uv_a,
                 const Eigen::Vector2d& uv_b, const PinholeCamera& camera, double min_parallax_deg, double max_px,
                 Eigen::Vector3d* X, double* parallax_deg = nullptr);

/// Pixel of a camera-frame point (z forward).
inline Eigen::Vector2d project(const PinholeCamera& c, const Eigen::Vector3d& p) {
  return {c.fx * p.x() / p.z() + c.cx, c.fy * p.y() / p.z() + c.cy};
}
/// Unit ray of an undistorted pixel.
inline Eigen::Vector3d ray(const PinholeCamera& c, const Eigen::Vector2d& uv) {
  return Eigen::Vector3d((uv.x() - c.cx) / c.fx, (uv.y() - c.cy) / c.fy, 1.0).normalized();
}

}  // namespace ssma_vo::detail
