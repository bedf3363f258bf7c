// VisualOdometry's state (pimpl), shared by visual_odometry.cpp (per-frame tracking) and
// vo_mapping.cpp (initialisation, keyframes, map upkeep). Internal.
#pragma once

#include <deque>
#include <opencv2/imgproc.hpp>
#include <unordered_map>

#include "feature_tracker.h"
#include "frame_checks.h"
#include "local_ba.h"
#include "ssma_vo/visual_odometry.h"
#include "vo_types.h"

namespace ssma_vo {

struct VisualOdometry::Impl {
  Impl(const PinholeCamera& camera, const VoConfig& config);

  // Per frame (visual_odometry.cpp).
  FrameResult process(const FrameInput& frame);
  /// Pose of the camera from PnP on the tracks with map points; false when lost.
  bool trackPose(const Eigen::Isometry3d& predicted, Eigen::Isometry3d* pose, int* inliers);
  /// The camera pose `dt` after the last frame without the images: rotation from the gyro
  /// (else the last motion), translation from the wheels (else the last motion), the last
  /// motion only for gaps up to 1 s.
  Eigen::Isometry3d propagate(double dt, double wheel_speed, const Eigen::Vector3d& gyro) const;
  void finish(FrameResult* r, const Eigen::Isometry3d& odom_to_camera, double dt, bool visual);

  // Map (vo_mapping.cpp).
  /// Two-view initialisation from the reference frame to the current one; true when a map
  /// started (then `*pose` is the current camera's).
  bool tryInitialise(double stamp, Eigen::Isometry3d* pose);
  /// A map from the reference frame alone: its corners below the horizon put on the ground
  /// plane at the camera's height. False when too few corners are there.
  bool initialiseOnGround(double stamp);
  /// A keyframe at the current frame with camera pose `pose` (refined by the BA on return).
  void addKeyframe(double stamp, Eigen::Isometry3d* pose);
  bool needKeyframe(double stamp, double flow_since_kf, int tracked_points) const;
  /// Ground plane of keyframe `kf` from its points; marks the inliers. Returns the camera's
  /// height over it in map units, NaN when there is no plane.
  double fitGround(detail::Keyframe& kf);
  /// Scales the window's keyframes and points by `s` about the newest keyframe.
  void rescaleWindow(double s);
  /// Scale of the new map's unit baseline: metres per unit, or NaN when unknown.
  double initialScale(const std::vector<Eigen::Vector3d>& points_ref, double wheel_distance);
  /// Forgets the map; the current frame becomes the reference of the next initialisation.
  void resetMap(const Eigen::Isometry3d& reference_pose);
  /// After a keyframe: prunes the map, re-bases the candidates, detects new corners.
  void finishKeyframe();
  void pruneMap();
  double medianFlowSince(bool since_reference) const;

  PinholeCamera camera;
  VoConfig config;
  double px_scale;
  Eigen::Vector3d nominal_down;  //!< the vehicle's down in the camera frame
  cv::Ptr<cv::CLAHE> clahe;
  detail::FrameChecker checker;
  detail::FeatureTracker tracker;
  VoStats stats;

  bool has_map = false;
  bool first_frame = true;
  double last_stamp = -1;
  double odometer = 0;            //!< m of wheel travel (NaN once a frame had no wheel speed)
  bool wheel_seen = false;
  Eigen::Isometry3d initial_base = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();       //!< odom_to_camera of the last frame
  Eigen::Isometry3d motion = Eigen::Isometry3d::Identity();     //!< last frame-to-frame camera motion
  double motion_dt = 0.1;
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();

  // Initialisation reference.
  Eigen::Isometry3d reference_pose = Eigen::Isometry3d::Identity();
  double reference_odometer = 0;
  int reference_tracks = 0;

  std::deque<detail::Keyframe> window;
  std::deque<double> heights;  //!< recent camera_height / fitted height ratios (scale filter)
  std::unordered_map<int, detail::MapPoint> points;
  int next_point = 0, next_kf = 0;
  int last_kf_points = 0;
  int last_ground_points = 0;
  double last_scale_correction = 1;
};

}  // namespace ssma_vo
