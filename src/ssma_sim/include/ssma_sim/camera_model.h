// Pinhole model and mounting of the front camera. ROS-free.
#pragma once

#include <Eigen/Geometry>

namespace ssma_sim {

/// Front camera parameters (defaults here; config/sensors.yaml overrides).
struct CameraConfig {
  bool enabled = true;
  int width = 320;                 //!< px
  int height = 240;                //!< px
  double horizontal_fov_deg = 60;  //!< deg
  double rate = 10.0;              //!< Hz of sim time
  double mount_x = 0.60;           //!< m ahead of base_link
  double mount_y = 0.0;            //!< m
  double mount_z = 0.78;           //!< m above base_link (at axle height)
  /// m of ground between the front bumper and the bottom edge of the view, on flat
  /// ground; sets the camera's downward pitch (the paper: about 2 m).
  double view_start_ahead_of_bumper = 2.0;
  double near_clip = 0.1;          //!< m
  double far_clip = 120.0;         //!< m
};

/// Intrinsics and the camera_link pose in base_link derived from a CameraConfig.
class CameraModel {
 public:
  /// `bumper_x`: m from base_link to the front bumper; `base_height`: m of base_link
  /// above flat ground with the vehicle at rest.
  CameraModel(const CameraConfig& config, double bumper_x, double base_height);

  double fx() const { return fx_; }
  double fy() const { return fx_; }
  double cx() const { return 0.5 * config_.width; }
  double cy() const { return 0.5 * config_.height; }
  /// Row-major 3x3 K, as sensor_msgs/CameraInfo wants it.
  Eigen::Matrix3d K() const;
  /// Downward pitch of camera_link, rad (positive looks down).
  double pitch() const { return pitch_; }
  /// camera_link (x forward, z up) in base_link.
  Eigen::Isometry3d baseToCameraLink() const;
  /// camera_optical_frame (z forward, x right, y down) in camera_link: a fixed rotation.
  static Eigen::Isometry3d linkToOptical();
  const CameraConfig& config() const { return config_; }

 private:
  CameraConfig config_;
  double fx_;
  double pitch_;
};

}  // namespace ssma_sim
