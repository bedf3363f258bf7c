// Internal state of the visual odometry shared by its parts (not installed).
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <vector>

namespace ssma_vo::detail {

/// A 3D point of the local map, in odom.
struct MapPoint {
  Eigen::Vector3d X = Eigen::Vector3d::Zero();
  bool ground = false;  //!< inlier of a keyframe's ground plane (its height residual is in the BA)
  int ground_kf = -1;   //!< that keyframe
  double parallax_deg = 90;  //!< angle between the rays it was triangulated from (90: put on the ground plane)
};

/// A keyframe: its camera pose and the map points it saw.
struct Keyframe {
  int id = 0;
  double stamp = 0;
  Eigen::Isometry3d odom_to_camera = Eigen::Isometry3d::Identity();
  struct Observation {
    int point = -1;
    Eigen::Vector2d uv = Eigen::Vector2d::Zero();  //!< undistorted pixel
  };
  std::vector<Observation> observations;
  bool has_ground = false;
  Eigen::Vector3d ground_down = Eigen::Vector3d::UnitY();  //!< ground plane's normal towards the ground, camera frame
  double odometer = 0;  //!< m the wheels had run at this keyframe (NaN: no wheel speed)
};

/// A corner followed from frame to frame.
struct Track {
  long id = 0;
  cv::Point2f px;                 //!< in the latest frame (raw image)
  int point = -1;                 //!< map point it observes, or -1 (a candidate)
  int birth_kf = -1;              //!< keyframe it was detected in (-1: the initialisation reference)
  Eigen::Vector2d birth_uv = Eigen::Vector2d::Zero();  //!< undistorted pixel there
  Eigen::Vector2d kf_uv = Eigen::Vector2d::Zero();     //!< undistorted pixel at the last keyframe
};

/// Rigid transform as world->camera angle-axis + translation, the bundle adjustment's pose.
struct PoseParams {
  double v[6] = {0, 0, 0, 0, 0, 0};
};
PoseParams toParams(const Eigen::Isometry3d& odom_to_camera);
Eigen::Isometry3d fromParams(const PoseParams& p);

/// Angle of the rotation, rad.
double rotationAngle(const Eigen::Matrix3d& R);

}  // namespace ssma_vo::detail
