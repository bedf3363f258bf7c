// The ground plane under the camera, fitted to map points (RANSAC, then least squares):
// its distance from the optical centre against the known camera height gives the scale.
// Internal.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace ssma_vo::detail {

struct GroundPlane {
  bool ok = false;
  Eigen::Vector3d down = Eigen::Vector3d::UnitY();  //!< unit normal towards the ground, camera frame
  double height = 0;                                 //!< distance of the optical centre from the plane
  std::vector<int> inliers;                          //!< into the input points
};

/// Fits the plane `down . p = height` to the camera-frame points `points` whose direction is
/// below the camera, nearer than `max_depth` (along the camera's view) and whose normal is
/// within `max_tilt_deg` of `nominal_down` (the vehicle's down seen from its camera). Points
/// within `inlier_distance` of the plane are inliers; fewer than `min_points`: not ok.
/// Deterministic (fixed-seed sampling).
GroundPlane fitGroundPlane(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& nominal_down,
                           double max_depth, double max_tilt_deg, double inlier_distance, int min_points);

}  // namespace ssma_vo::detail
