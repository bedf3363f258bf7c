// Pinhole camera of the visual odometry, and the intrinsics files it reads. ROS-free.
#pragma once

#include <Eigen/Core>
#include <array>
#include <stdexcept>
#include <string>

namespace ssma_vo {

/// A missing, unreadable or malformed intrinsics file; what() names the file and the fault.
class IntrinsicsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Pinhole intrinsics with optional radial-tangential (plumb bob) distortion.
struct PinholeCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;  //!< px; 0 in a file that does not say (KITTI calib.txt)
  std::array<double, 5> dist{{0, 0, 0, 0, 0}};  //!< k1 k2 p1 p2 k3

  bool distorted() const { return dist[0] != 0 || dist[1] != 0 || dist[2] != 0 || dist[3] != 0 || dist[4] != 0; }
  /// Throws IntrinsicsError (starting with `what`) unless fx, fy > 0, the principal point
  /// is inside the image (when the size is known) and every value is finite.
  void validate(const std::string& what) const;
  Eigen::Matrix3d K() const;
};

/// Reads intrinsics from `path`, by its form:
///  - KITTI odometry `calib.txt`: lines `P0: ...` (12 numbers, a 3x4 projection); `camera`
///    picks the line (0 for image_0/, 2 for image_2/);
///  - YAML with `fx, fy, cx, cy` [, `width, height`, `dist: [k1, k2, p1, p2, k3]`];
///  - a ROS camera_info YAML (`image_width`, `image_height`, `camera_matrix: {data: [...]}`,
///    `distortion_coefficients: {data: [...]}`), as camera_calibration writes it.
/// Throws IntrinsicsError naming the file and what is wrong with it.
PinholeCamera loadIntrinsics(const std::string& path, int camera = 0);

}  // namespace ssma_vo
