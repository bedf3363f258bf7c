// ROS layer of the visual odometry: parameters -> VoConfig/VoNodeConfig, camera frames ->
// VisualOdometry, poses out.
//
// Inputs
//   camera/image_raw     sensor_msgs/Image rgb8, bgr8 or mono8
//   camera/camera_info   sensor_msgs/CameraInfo: K, D (plumb_bob or none), width x height, from
//                        the first valid message; an invalid one is counted and named on
//                        /diagnostics, and the node waits for a valid one
//   vehicle/state        ssma_msgs/VehicleState: `speed` (m/s) nearest to a frame's stamp ->
//                        FrameInput::wheel_speed
//   ground_truth/odom    nav_msgs/Odometry, with initial_pose ground_truth only: the pose at
//                        the first frame's stamp becomes the start; nothing after it is read
//   TF                   base_frame -> camera frame (static): VoConfig::base_to_camera and,
//                        unless camera_height is given, the camera's height
// Outputs
//   vo/odom              nav_msgs/Odometry odom_frame -> base_frame at the image's stamp: pose,
//                        its covariance, twist in base_frame
//   TF                   odom_frame -> base_frame (publish_tf)
//   vo/points            sensor_msgs/PointCloud2 float32 x, y, z in odom_frame: the local map,
//                        at keyframes or at points_rate
//   /diagnostics         1 Hz: state, counters, issues by kind, dropped messages by reason
//   trajectory_file      TUM, rewritten atomically every trajectory_period s and at shutdown
//
// Dropped and counted by reason ("dropped <reason>" on /diagnostics), the node going on:
// images in an unsupported encoding, with a bad layout, before a valid camera_info, of
// another size than it, stamped at or before the previous frame, without a frame id or a
// camera transform, before the ground-truth start pose (initial_pose ground_truth),
// replaced while the worker was busy ("skipped behind"); invalid camera_info; vehicle states
// with a non-finite speed.
//
// ROS time going back (a restarted simulator, a looped bag) starts the odometry over: a new
// start pose, an empty trajectory; counted as "time jumped back".
//
// Threads: the callbacks (one spinner) check and convert; one worker thread runs the
// odometry on the newest frame, so a slow frame never holds the callback queue, and a frame
// replaced before the worker took it is counted ("skipped behind").
#pragma once

#include <diagnostic_msgs/DiagnosticArray.h>
#include <nav_msgs/Odometry.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_broadcaster.h>
#include <tf2_ros/transform_listener.h>

#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "ssma_msgs/VehicleState.h"
#include "ssma_vo/trajectory_io.h"
#include "ssma_vo/visual_odometry.h"
#include "vo_node_config.h"

namespace ssma_vo {

/// The node's parameters: the core's and its own.
struct VoParams {
  VoConfig vo;
  VoNodeConfig node;
};

/// Reads and validates the private parameters of `pnh`; throws ConfigError naming a bad key.
/// Needs no clock, so that a bad parameter stops the node before it waits for one.
VoParams readVoParams(const ros::NodeHandle& pnh);

class VoNode {
 public:
  /// Subscribes, advertises and starts the worker.
  VoNode(ros::NodeHandle& nh, const VoParams& params);
  /// Stops the worker and writes the trajectory file a last time.
  ~VoNode();
  VoNode(const VoNode&) = delete;
  VoNode& operator=(const VoNode&) = delete;

 private:
  /// A frame that passed the checks, waiting for the worker.
  struct Pending {
    sensor_msgs::Image::ConstPtr msg;  //!< owns the pixels `input.image` points into
    FrameInput input;
  };
  struct Sample {
    double stamp;
    double value;
  };
  struct StampedOdom {
    double stamp;
    Eigen::Isometry3d pose;
  };

  void onImage(const sensor_msgs::Image::ConstPtr& msg);
  void onCameraInfo(const sensor_msgs::CameraInfo::ConstPtr& msg);
  void onState(const ssma_msgs::VehicleState::ConstPtr& msg);
  void onImu(const sensor_msgs::Imu::ConstPtr& msg);
  void onGroundTruth(const nav_msgs::Odometry::ConstPtr& msg);
  /// After ROS time went back: forgets the old timeline; the worker starts a new odometry
  /// (under mutex_).
  void restart();
  /// Counts a dropped message by `reason` (under mutex_).
  void drop(const std::string& reason);
  /// base_to_camera (and the camera's height) from TF; false (the frame dropped and counted)
  /// while it is not available or not usable (under mutex_).
  bool lookupCamera(const std::string& frame);
  /// The wheel speed nearest to `stamp` within wheel_max_age, else NaN (under mutex_).
  double wheelSpeedAt(double stamp) const;
  /// Mean gyro rate (base_link) of the IMU samples in (t0, t1], else NaN (under mutex_).
  Eigen::Vector3d gyroBetween(double t0, double t1) const;
  /// The ground-truth pose at `stamp` from the buffered messages; false when they do not
  /// cover it yet (under mutex_).
  bool groundTruthAt(double stamp, Eigen::Isometry3d* pose) const;

  void work();
  /// Creates the odometry on the first frame (false: the frame is dropped, counted).
  bool start(double stamp);
  void publish(const std_msgs::Header& header, const FrameResult& r);
  void publishPoints(const std_msgs::Header& header);
  void publishDiagnostics();
  void writeTrajectory();

  ros::NodeHandle nh_;
  VoConfig vo_config_;
  VoNodeConfig cfg_;
  tf2_ros::Buffer tf_buffer_;
  tf2_ros::TransformListener tf_listener_;
  tf2_ros::TransformBroadcaster tf_broadcaster_;
  ros::Subscriber image_sub_, info_sub_, state_sub_, imu_sub_, truth_sub_;
  ros::Publisher odom_pub_, points_pub_, diag_pub_;
  ros::Timer diag_timer_;
  ros::WallTimer trajectory_timer_;

  mutable std::mutex mutex_;  // everything below that both threads touch
  std::condition_variable wake_;
  bool stopping_ = false;
  std::unique_ptr<Pending> pending_;
  bool have_camera_ = false;
  PinholeCamera camera_;
  std::string camera_info_error_;  //!< why the last refused CameraInfo was refused
  bool have_extrinsics_ = false;
  double last_stamp_ = -1.0;  //!< of the newest frame accepted
  std::deque<Sample> wheel_;
  struct GyroSample {
    double stamp;
    Eigen::Vector3d rate;  //!< rad/s in base_link
  };
  std::deque<GyroSample> gyro_;
  double last_frame_stamp_ = -1.0;  //!< of the frame the worker took last (gyro interval start)
  std::deque<StampedOdom> truth_;
  bool started_ = false;  //!< the odometry has its start pose
  bool restart_ = false;  //!< the worker must drop its odometry (the clock went back)
  ros::Time last_now_;    //!< ROS time at the newest image
  uint64_t time_jumps_ = 0;
  std::map<std::string, uint64_t> dropped_;  //!< messages dropped, by reason
  uint64_t images_ = 0, camera_infos_ = 0, states_ = 0, imus_ = 0;
  VoStats stats_;            //!< copy of the odometry's counters after each frame
  FrameResult last_;         //!< of the newest frame processed
  double worst_ms_ = 0.0;    //!< slowest frame since the last diagnostics
  std::vector<StampedPose> trajectory_;
  size_t trajectory_written_ = 0;  //!< poses in the file
  uint64_t trajectory_failures_ = 0;
  std::string last_drop_;          //!< reason of the newest dropped message
  uint64_t reported_dropped_ = 0;  //!< drops at the previous diagnostics (timer only)
  long reported_frames_ = 0;       //!< frames processed at the previous diagnostics (timer only)

  std::unique_ptr<VisualOdometry> vo_;  // worker only
  double last_points_stamp_ = -1e18;     // worker only
  std::thread worker_;
};

}  // namespace ssma_vo
