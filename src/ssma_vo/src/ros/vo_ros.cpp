// vo_node's set-up and inputs: parameters, camera intrinsics and extrinsics, the frame checks,
// wheel speed and the ground-truth start pose. The worker and the outputs are in
// vo_ros_worker.cpp.
#include "vo_ros.h"

#include <tf2_eigen/tf2_eigen.h>

#include <cmath>
#include <filesystem>

#include "ssma_config/xmlrpc_yaml.h"
#include "ssma_vo/config_loader.h"

namespace ssma_vo {

namespace {

/// Messages older than this (s) before the newest are forgotten.
constexpr double kHistory = 2.0;

bool finite(const geometry_msgs::Pose& p) {
  const auto& x = p.position;
  const auto& q = p.orientation;
  return std::isfinite(x.x) && std::isfinite(x.y) && std::isfinite(x.z) && std::isfinite(q.x) && std::isfinite(q.y) &&
         std::isfinite(q.z) && std::isfinite(q.w) && q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w > 1e-6;
}

/// The camera of a CameraInfo; throws IntrinsicsError saying what is wrong with it.
PinholeCamera cameraOf(const sensor_msgs::CameraInfo& m) {
  PinholeCamera c;
  c.fx = m.K[0], c.cx = m.K[2], c.fy = m.K[4], c.cy = m.K[5];
  c.width = static_cast<int>(m.width), c.height = static_cast<int>(m.height);
  if (m.width == 0 || m.height == 0) throw IntrinsicsError("camera_info: zero image size");
  bool zero = true;
  for (const double d : m.D) zero = zero && d == 0.0;
  if (!zero) {
    if (m.distortion_model != "plumb_bob" || m.D.size() != 5)
      throw IntrinsicsError("camera_info: distortion model '" + m.distortion_model + "' with " +
                            std::to_string(m.D.size()) + " coefficients (plumb_bob with 5 is supported)");
    for (int i = 0; i < 5; ++i) c.dist[i] = m.D[i];
  }
  c.validate("camera_info");
  return c;
}

}  // namespace

VoParams readVoParams(const ros::NodeHandle& pnh) {
  XmlRpc::XmlRpcValue params;
  YAML::Node root(YAML::NodeType::Map);
  if (pnh.getParam("", params)) root = ssma_config::xmlRpcToYaml(params);
  VoParams p;
  p.vo = loadVoConfig(root, voNodeConfigKeys());
  p.node = loadVoNodeConfig(root);
  return p;
}

VoNode::VoNode(ros::NodeHandle& nh, const VoParams& params)
    : nh_(nh), vo_config_(params.vo), cfg_(params.node), tf_listener_(tf_buffer_) {
  odom_pub_ = nh.advertise<nav_msgs::Odometry>("vo/odom", 20);
  points_pub_ = nh.advertise<sensor_msgs::PointCloud2>("vo/points", 2);
  diag_pub_ = nh.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  // Queues of a few messages: the callbacks are quick, and the worker keeps the newest frame.
  image_sub_ = nh.subscribe("camera/image_raw", 3, &VoNode::onImage, this, ros::TransportHints().tcpNoDelay());
  info_sub_ = nh.subscribe("camera/camera_info", 3, &VoNode::onCameraInfo, this);
  state_sub_ = nh.subscribe("vehicle/state", 50, &VoNode::onState, this);
  imu_sub_ = nh.subscribe("imu/data", 200, &VoNode::onImu, this);
  if (cfg_.initial_pose == InitialPose::kGroundTruth)
    truth_sub_ = nh.subscribe("ground_truth/odom", 50, &VoNode::onGroundTruth, this);
  diag_timer_ = nh.createTimer(ros::Duration(1.0), [this](const ros::TimerEvent&) { publishDiagnostics(); });
  if (!cfg_.trajectory_file.empty()) {
    // A folder of its own for a run's outputs is the usual request; one that cannot be made
    // shows as write failures on /diagnostics.
    std::error_code ec;
    const std::filesystem::path dir = std::filesystem::path(cfg_.trajectory_file).parent_path();
    if (!dir.empty()) std::filesystem::create_directories(dir, ec);
    trajectory_timer_ = nh.createWallTimer(ros::WallDuration(cfg_.trajectory_period),
                                           [this](const ros::WallTimerEvent&) { writeTrajectory(); });
  }
  worker_ = std::thread(&VoNode::work, this);
  ROS_INFO("vo: scale from %s, start pose %s, %s%s", toString(vo_config_.scale_source).c_str(),
           toString(cfg_.initial_pose).c_str(), cfg_.publish_tf ? "publishing TF " : "no TF ",
           (cfg_.odom_frame + " -> " + cfg_.base_frame).c_str());
}

VoNode::~VoNode() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (worker_.joinable()) worker_.join();
  if (!cfg_.trajectory_file.empty()) writeTrajectory();
}

void VoNode::drop(const std::string& reason) {
  ++dropped_[reason];
  last_drop_ = reason;
}

void VoNode::onCameraInfo(const sensor_msgs::CameraInfo::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++camera_infos_;
  if (have_camera_) return;  // the intrinsics of the first valid message hold
  try {
    camera_ = cameraOf(*msg);
  } catch (const IntrinsicsError& e) {
    drop("invalid camera_info");
    camera_info_error_ = e.what();
    ROS_WARN_THROTTLE(5.0, "vo: %s; waiting for a valid one", e.what());
    return;
  }
  have_camera_ = true;
  camera_info_error_.clear();
  ROS_INFO("vo: camera %dx%d, f %.1f %.1f, c %.1f %.1f%s", camera_.width, camera_.height, camera_.fx, camera_.fy,
           camera_.cx, camera_.cy, camera_.distorted() ? ", plumb_bob distortion" : "");
}

bool VoNode::lookupCamera(const std::string& frame) {
  Eigen::Isometry3d t;
  try {
    t = tf2::transformToEigen(tf_buffer_.lookupTransform(cfg_.base_frame, frame, ros::Time(0)));
  } catch (const tf2::TransformException& e) {
    drop("no transform");
    ROS_WARN_THROTTLE(5.0, "vo: no transform %s -> %s yet: %s", cfg_.base_frame.c_str(), frame.c_str(), e.what());
    return false;
  }
  const double height = cfg_.camera_height_given ? vo_config_.camera_height : t.translation().z() + cfg_.base_height;
  VoConfig config = vo_config_;
  config.base_to_camera = t;
  config.camera_height = height;
  try {
    config.validate();
  } catch (const std::invalid_argument& e) {
    drop("bad camera pose");
    ROS_ERROR_THROTTLE(5.0, "vo: camera '%s' %.3f m over the ground (z %.3f in %s + base_height %.3f): %s",
                       frame.c_str(), height, t.translation().z(), cfg_.base_frame.c_str(), cfg_.base_height, e.what());
    return false;
  }
  vo_config_ = config;
  have_extrinsics_ = true;
  ROS_INFO("vo: camera '%s' at (%.3f, %.3f, %.3f) in %s, %.3f m over the ground%s", frame.c_str(),
           t.translation().x(), t.translation().y(), t.translation().z(), cfg_.base_frame.c_str(), height,
           cfg_.camera_height_given ? " (camera_height)" : "");
  return true;
}

void VoNode::onImage(const sensor_msgs::Image::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++images_;
  const ros::Time now = ros::Time::now();
  if (now < last_now_) restart();
  last_now_ = now;
  int type = CV_8UC3;
  size_t channels = 3;
  bool bgr = false;
  if (msg->encoding == "bgr8") {
    bgr = true;
  } else if (msg->encoding == "mono8") {
    type = CV_8UC1, channels = 1;
  } else if (msg->encoding != "rgb8") {
    drop("unsupported encoding");
    ROS_WARN_THROTTLE(5.0, "vo: image dropped: encoding '%s' (rgb8, bgr8 or mono8)", msg->encoding.c_str());
    return;
  }
  if (msg->width == 0 || msg->height == 0 || msg->step < msg->width * channels ||
      msg->data.size() < static_cast<size_t>(msg->step) * msg->height) {
    drop("bad layout");
    ROS_WARN_THROTTLE(5.0, "vo: image dropped: %ux%u, step %u, %zu bytes", msg->width, msg->height, msg->step,
                      msg->data.size());
    return;
  }
  if (!have_camera_) {
    drop("no camera_info");
    return;
  }
  if (static_cast<int>(msg->width) != camera_.width || static_cast<int>(msg->height) != camera_.height) {
    drop("size mismatch");
    ROS_WARN_THROTTLE(5.0, "vo: image dropped: %ux%u, the camera_info says %dx%d", msg->width, msg->height,
                      camera_.width, camera_.height);
    return;
  }
  const double stamp = msg->header.stamp.toSec();
  if (stamp <= last_stamp_) {
    drop("stamp not increasing");
    ROS_WARN_THROTTLE(5.0, "vo: image dropped: stamped %.3f, not after the previous frame's %.3f", stamp, last_stamp_);
    return;
  }
  if (!have_extrinsics_) {
    const std::string frame = cfg_.camera_frame.empty() ? msg->header.frame_id : cfg_.camera_frame;
    if (frame.empty()) {
      drop("no frame id");
      return;
    }
    if (!lookupCamera(frame)) return;
  }
  auto p = std::make_unique<Pending>();
  p->msg = msg;
  p->input.stamp = stamp;
  p->input.image = cv::Mat(static_cast<int>(msg->height), static_cast<int>(msg->width), type,
                           const_cast<uint8_t*>(msg->data.data()), msg->step);
  p->input.bgr = bgr;
  if (pending_) drop("skipped behind");  // the worker did not take the previous frame in time
  pending_ = std::move(p);
  last_stamp_ = stamp;
  wake_.notify_one();
}

void VoNode::onState(const ssma_msgs::VehicleState::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++states_;
  // Wheel odometry: the wheels' mean rotation times their radius (base_link is at axle
  // height, so base_height is the radius). Not the message's `speed`, which is the
  // simulator's ground truth; the wheels slip, which is the point of the ground scale.
  double rpm = 0;
  for (float w : msg->wheel_rpm) rpm += w / 4.0;
  const double speed = rpm * 2.0 * M_PI / 60.0 * cfg_.base_height;
  if (!std::isfinite(speed)) {
    drop("wheel speed not finite");
    ROS_WARN_THROTTLE(5.0, "vo: vehicle state dropped: wheel rpm not finite");
    return;
  }
  const double stamp = msg->header.stamp.toSec();
  if (!wheel_.empty() && stamp < wheel_.back().stamp) wheel_.clear();  // the clock went back
  wheel_.push_back({stamp, speed});
  while (wheel_.front().stamp < stamp - kHistory) wheel_.pop_front();
}

void VoNode::onGroundTruth(const nav_msgs::Odometry::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (started_) {  // only the start pose is ever taken from the ground truth
    truth_sub_.shutdown();
    return;
  }
  if (!finite(msg->pose.pose)) {
    drop("ground truth not finite");
    return;
  }
  const double stamp = msg->header.stamp.toSec();
  if (!truth_.empty() && stamp < truth_.back().stamp) truth_.clear();
  const auto& p = msg->pose.pose;
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  t.linear() = Eigen::Quaterniond(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z)
                   .normalized()
                   .toRotationMatrix();
  truth_.push_back({stamp, t});
  while (truth_.front().stamp < stamp - kHistory) truth_.pop_front();
}

void VoNode::restart() {
  ++time_jumps_;
  ROS_WARN("vo: ROS time went back %.3f s (a restarted simulator, a looped bag): the odometry starts over",
           (last_now_ - ros::Time::now()).toSec());
  restart_ = true;
  started_ = false;
  pending_.reset();
  last_stamp_ = -1.0;
  wheel_.clear();
  gyro_.clear();
  last_frame_stamp_ = -1.0;
  truth_.clear();
  trajectory_.clear();
  trajectory_written_ = 0;
  if (cfg_.initial_pose == InitialPose::kGroundTruth)
    truth_sub_ = nh_.subscribe("ground_truth/odom", 50, &VoNode::onGroundTruth, this);
}

void VoNode::onImu(const sensor_msgs::Imu::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++imus_;
  const Eigen::Vector3d w(msg->angular_velocity.x, msg->angular_velocity.y, msg->angular_velocity.z);
  if (!w.allFinite()) {
    drop("imu rate not finite");
    return;
  }
  // The IMU's axes in base_link, from the static TF (the simulator: imu_link, not rotated).
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  if (!msg->header.frame_id.empty() && msg->header.frame_id != cfg_.base_frame) {
    try {
      const auto tf = tf_buffer_.lookupTransform(cfg_.base_frame, msg->header.frame_id, ros::Time(0));
      const auto& q = tf.transform.rotation;
      R = Eigen::Quaterniond(q.w, q.x, q.y, q.z).toRotationMatrix();
    } catch (const tf2::TransformException&) {
      drop("imu frame not in TF");
      return;
    }
  }
  const double stamp = msg->header.stamp.toSec();
  if (!gyro_.empty() && stamp < gyro_.back().stamp) gyro_.clear();  // the clock went back
  gyro_.push_back({stamp, R * w});
  while (gyro_.front().stamp < stamp - kHistory) gyro_.pop_front();
}

Eigen::Vector3d VoNode::gyroBetween(double t0, double t1) const {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int n = 0;
  for (const GyroSample& g : gyro_)
    if (g.stamp > t0 && g.stamp <= t1) sum += g.rate, ++n;
  if (n == 0) return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  return sum / n;
}

double VoNode::wheelSpeedAt(double stamp) const {
  double best = std::numeric_limits<double>::quiet_NaN(), gap = cfg_.wheel_max_age;
  for (const Sample& s : wheel_)
    if (std::abs(s.stamp - stamp) <= gap) gap = std::abs(s.stamp - stamp), best = s.value;
  return best;
}

bool VoNode::groundTruthAt(double stamp, Eigen::Isometry3d* pose) const {
  const double tol = cfg_.initial_pose_tolerance;
  for (size_t i = 0; i < truth_.size(); ++i) {
    const StampedOdom& b = truth_[i];
    if (b.stamp < stamp) continue;
    if (b.stamp - stamp > tol) return false;
    if (i == 0 || stamp - truth_[i - 1].stamp > tol) {
      *pose = b.pose;
      return true;
    }
    const StampedOdom& a = truth_[i - 1];
    const double s = b.stamp > a.stamp ? (stamp - a.stamp) / (b.stamp - a.stamp) : 1.0;
    pose->setIdentity();
    pose->translation() = (1 - s) * a.pose.translation() + s * b.pose.translation();
    const Eigen::Quaterniond qa(a.pose.linear()), qb(b.pose.linear());
    pose->linear() = qa.slerp(s, qb).toRotationMatrix();
    return true;
  }
  // Every message is older than the frame. The simulator sends the odometry of a tick before
  // that tick's image, so this is a gap in the ground truth: the newest pose, if near enough.
  if (truth_.empty() || stamp - truth_.back().stamp > tol) return false;
  *pose = truth_.back().pose;
  return true;
}

}  // namespace ssma_vo
