// Trajectories in the TUM format (`stamp tx ty tz qx qy qz qw`, one pose a line), the form
// evo and the TUM/KITTI tools read. ROS-free.
#pragma once

#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace ssma_vo {

struct StampedPose {
  double stamp = 0;  //!< s
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
};

/// Writes `poses` to `path` atomically (ssma_config/atomic_file.h: the old file or the new
/// one, never a part). Returns false with the reason in `error`.
bool writeTumTrajectory(const std::string& path, const std::vector<StampedPose>& poses, std::string* error = nullptr);

/// Reads a TUM trajectory; throws std::runtime_error naming the file and line at fault.
std::vector<StampedPose> readTumTrajectory(const std::string& path);

}  // namespace ssma_vo
