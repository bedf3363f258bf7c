// Monocular visual odometry ("SLAM-lite"): KLT-tracked corners, two-view initialisation
// (essential matrix), PnP tracking, keyframes, a sliding-window bundle adjustment in Ceres
// with a robust loss, and metric scale from the camera's known height over the ground
// plane (optionally wheel odometry). ROS-free: frames in, poses out.
#pragma once

#include <Eigen/Geometry>
#include <limits>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "ssma_vo/camera.h"

namespace ssma_vo {

/// Where metric scale comes from.
enum class ScaleSource {
  kGround,  //!< the camera's height over the ground plane fitted to the points below it
  kWheel,   //!< the distance the wheels report between keyframes
  kBoth,    //!< both constraints in the bundle adjustment
  kNone,    //!< none: the first baseline is 1 (a scale-free trajectory, Sim(3) evaluation only)
};
ScaleSource scaleSourceFromString(const std::string& name);  //!< "ground" | "wheel" | "both" | "none"
std::string toString(ScaleSource source);

/// Parameters (defaults here; config/vo.yaml overrides). Pixel sizes are for a 320 px wide
/// image and scale with the width.
struct VoConfig {
  /// camera_optical_frame (z forward, x right, y down) in base_link.
  Eigen::Isometry3d base_to_camera = Eigen::Isometry3d::Identity();
  double camera_height = 0.95;       //!< m of the optical centre above the ground, vehicle at rest
  ScaleSource scale_source = ScaleSource::kGround;

  bool equalize = true;              //!< contrast-limited histogram equalisation before tracking
  int max_features = 250;            //!< tracked corners kept
  double min_feature_distance = 8;   //!< px between corners
  double corner_quality = 0.005;     //!< goodFeaturesToTrack quality level
  int klt_window = 15;               //!< px (odd)
  int klt_levels = 3;                //!< pyramid levels above the image
  double klt_max_fb_error = 1.0;     //!< px: forward-backward check
  double ransac_px = 1.5;            //!< px: PnP / essential-matrix inlier threshold
  int min_inliers = 20;              //!< PnP inliers below which tracking is lost

  double init_parallax_px = 12;      //!< median flow before two-view initialisation
  int init_min_points = 50;          //!< triangulated points a map starts with
  double min_triangulation_deg = 0.5;//!< ray angle of a new point
  double still_px = 0.3;             //!< median flow below which the camera did not move
  /// A start whose scaled motion is beyond this times the wheels' distance since its
  /// reference (+ 0.2 m) is refused: the wheels slip, so they may say more than the ground
  /// moved, never much less (0: no check; needs the wheel speed).
  double init_wheel_ratio = 1.5;
  /// m/s: a wheel speed beyond this (the vehicle's top speed and some slip) is the wheels
  /// spinning, not the vehicle moving: while not tracking, such a frame's pose is held rather
  /// than carried on by the wheels (0: no check).
  double wheel_max_speed = 3.5;

  double keyframe_parallax_px = 14;  //!< median flow since the last keyframe for a new one
  double keyframe_tracked_ratio = 0.6; //!< or: fewer tracked map points than this share
  double keyframe_max_interval = 1.0;  //!< s: or this long since the last one (when moving)
  int window = 7;                    //!< keyframes in the bundle adjustment
  int ba_iterations = 8;
  double huber_px = 1.5;

  double ground_max_depth = 10.0;    //!< m ahead: points used for the ground plane
  double ground_max_tilt_deg = 15.0; //!< fitted plane's normal off the vehicle's up
  double ground_inlier = 0.04;       //!< m: plane inlier distance (RANSAC)
  int ground_min_points = 12;        //!< inliers for a plane
  double ground_min_parallax_deg = 1.0;  //!< ray angle of a triangulated point used for the plane
  /// Scale from the ground: at each keyframe, the median of the last ground_filter_frames
  /// ratios camera_height / fitted height rescales the window about the newest keyframe, by
  /// at most ground_max_step; the bundle adjustment then keeps its two oldest keyframes.
  int ground_filter_frames = 7;
  double ground_max_step = 0.05;     //!< largest relative scale change at one keyframe
  /// Also a ground-height residual per ground point in the bundle adjustment (then only the
  /// oldest keyframe is held). Off: on the simulator it let the window's scale run away
  /// (docs/experiments.md).
  bool ground_residuals = false;
  double ground_sigma = 0.02;        //!< m: ground height residual's standard deviation
  double wheel_sigma = 0.05;         //!< relative: wheel distance residual's standard deviation

  double min_frame_mean = 8;         //!< grey mean below: black frame
  double max_frame_mean = 247;       //!< above: saturated frame
  double min_corners = 15;           //!< corners a keyframe finds below: textureless frame (said, still tracked)
  double blur_ratio = 0.2;           //!< Laplacian variance below this share of the recent median: blurred
  double dropped_gap = 1.8;          //!< stamp gap over this many frame periods: frames dropped

  /// Throws std::invalid_argument naming the field when a value is out of range.
  void validate() const;
};

/// One camera frame.
struct FrameInput {
  double stamp = 0;                  //!< s
  cv::Mat image;                     //!< CV_8UC1, or CV_8UC3 (rgb: `bgr` false)
  bool bgr = false;
  double wheel_speed = std::numeric_limits<double>::quiet_NaN();  //!< m/s, signed; NaN: none
  /// rad/s of base_link in base_link, the mean since the previous frame (an IMU's gyro);
  /// NaN: none. Predicts the rotation for tracking, and propagates it while not tracking.
  Eigen::Vector3d gyro = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
};

enum class TrackStatus {
  kTracking,      //!< pose from the images
  kStill,         //!< the camera did not move: pose held
  kInitializing,  //!< no map yet (first start or after a loss): pose propagated
  kLost,          //!< tracking failed on this frame (the map is reset, re-initialising)
  kRejected,      //!< the frame was not usable (see `issue`): pose propagated
};
std::string toString(TrackStatus status);

/// What process() made of one frame.
struct FrameResult {
  TrackStatus status = TrackStatus::kInitializing;
  bool visual = false;               //!< pose from the images (kTracking, kStill with a map)
  Eigen::Isometry3d odom_to_base = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d odom_to_camera = Eigen::Isometry3d::Identity();
  /// Of odom_to_base, ROS order (x y z roll pitch yaw), grown with the distance travelled.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Identity();
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();  //!< m/s of base_link, in base_link
  Eigen::Vector3d angular_velocity = Eigen::Vector3d::Zero();  //!< rad/s, in base_link
  bool keyframe = false;
  bool reinitialised = false;        //!< a map (re)started on this frame
  int tracked = 0;                   //!< corners tracked into the frame
  int inliers = 0;                   //!< PnP inliers
  int ground_points = 0;             //!< ground-plane inliers at the last keyframe
  double scale_correction = 1;       //!< factor the last keyframe's bundle adjustment applied
  std::string issue;                 //!< empty, or what was wrong with the frame
  double ms = 0;                     //!< processing time
};

/// Counters over the run.
struct VoStats {
  long frames = 0, tracking = 0, still = 0, initializing = 0, lost = 0, rejected = 0;
  long keyframes = 0, initialisations = 0, tracking_losses = 0;
  long starts_beyond_wheels = 0;  //!< starts refused by init_wheel_ratio
  long wheel_spin = 0;            //!< frames not tracked whose wheel speed was beyond wheel_max_speed (held)
  std::map<std::string, long> issues;  //!< frames per issue kind ("black frame", ...)
  double total_ms = 0;
};

/// The odometry. One instance per camera; not thread-safe.
class VisualOdometry {
 public:
  /// Throws IntrinsicsError / std::invalid_argument on bad intrinsics or config.
  VisualOdometry(const PinholeCamera& camera, const VoConfig& config);
  ~VisualOdometry();
  VisualOdometry(const VisualOdometry&) = delete;
  VisualOdometry& operator=(const VisualOdometry&) = delete;

  /// The odom -> base_link pose the trajectory starts from (default identity). Before the
  /// first frame.
  void setInitialPose(const Eigen::Isometry3d& odom_to_base);

  FrameResult process(const FrameInput& frame);

  /// Points of the local map (keyframes in the window), in odom.
  std::vector<Eigen::Vector3d> localPoints() const;
  const VoStats& stats() const;
  const PinholeCamera& camera() const;
  const VoConfig& config() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ssma_vo
