// Pinhole model and mounting of the front camera.
#include "ssma_sim/camera_model.h"

#include <cmath>
#include <stdexcept>

namespace ssma_sim {

CameraModel::CameraModel(const CameraConfig& config, double bumper_x, double base_height)
    : config_(config) {
  if (config_.width <= 0 || config_.height <= 0) {
    throw std::invalid_argument("CameraModel: image width and height must be positive");
  }
  if (!(config_.horizontal_fov_deg > 0.0 && config_.horizontal_fov_deg < 180.0)) {
    throw std::invalid_argument("CameraModel: horizontal_fov_deg must lie in (0, 180)");
  }
  const double hfov = config_.horizontal_fov_deg * M_PI / 180.0;
  fx_ = 0.5 * config_.width / std::tan(0.5 * hfov);
  // Square pixels: the vertical half-FOV follows from fy = fx and the image height.
  const double half_vfov = std::atan(0.5 * config_.height / fx_);
  // Tilt the camera down just enough that the ray through the bottom edge of the image
  // meets flat ground view_start_ahead_of_bumper metres in front of the bumper.
  const double ground_dist = (bumper_x - config_.mount_x) + config_.view_start_ahead_of_bumper;
  const double cam_height = base_height + config_.mount_z;
  pitch_ = std::atan2(cam_height, ground_dist) - half_vfov;
}

Eigen::Matrix3d CameraModel::K() const {
  Eigen::Matrix3d k;
  k << fx(), 0.0, cx(),  //
      0.0, fy(), cy(),   //
      0.0, 0.0, 1.0;
  return k;
}

Eigen::Isometry3d CameraModel::baseToCameraLink() const {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = Eigen::Vector3d(config_.mount_x, config_.mount_y, config_.mount_z);
  // A positive rotation about +y turns +x towards -z, i.e. the camera looks down.
  t.linear() = Eigen::AngleAxisd(pitch_, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return t;
}

Eigen::Isometry3d CameraModel::linkToOptical() {
  // Columns are the optical axes expressed in camera_link: optical x (right) = -y,
  // optical y (down) = -z, optical z (forward) = +x. This is the usual
  // rpy = (-pi/2, 0, -pi/2) of a ROS camera_optical_frame.
  Eigen::Matrix3d r;
  r << 0.0, 0.0, 1.0,  //
      -1.0, 0.0, 0.0,  //
      0.0, -1.0, 0.0;
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = r;
  return t;
}

}  // namespace ssma_sim
