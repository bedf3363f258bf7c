// vo_node's worker and outputs: the odometry on the newest frame, /vo/odom, TF, /vo/points,
// /diagnostics and the trajectory file. The set-up and inputs are in vo_ros.cpp.
#include <geometry_msgs/TransformStamped.h>

#include <algorithm>
#include <cstring>
#include <sstream>

#include "vo_ros.h"

namespace ssma_vo {

namespace {

diagnostic_msgs::KeyValue kv(const std::string& key, const std::string& value) {
  diagnostic_msgs::KeyValue k;
  k.key = key;
  k.value = value;
  return k;
}

diagnostic_msgs::KeyValue kv(const std::string& key, double value) {
  std::ostringstream s;
  s << value;
  return kv(key, s.str());
}

}  // namespace

void VoNode::work() {
  for (;;) {
    std::unique_ptr<Pending> p;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [this] { return stopping_ || pending_; });
      if (stopping_) return;
      p = std::move(pending_);
      p->input.wheel_speed = wheelSpeedAt(p->input.stamp);
      if (last_frame_stamp_ >= 0 && last_frame_stamp_ < p->input.stamp)
        p->input.gyro = gyroBetween(last_frame_stamp_, p->input.stamp);
      last_frame_stamp_ = p->input.stamp;
      if (restart_) {
        restart_ = false;
        vo_.reset();
        last_points_stamp_ = -1e18;
      }
    }
    if (!vo_ && !start(p->input.stamp)) continue;
    FrameResult r;
    try {
      r = vo_->process(p->input);
    } catch (const std::exception& e) {
      ROS_ERROR_THROTTLE(5.0, "vo: frame at %.3f failed: %s", p->input.stamp, e.what());
      std::lock_guard<std::mutex> lock(mutex_);
      drop("odometry failed");
      continue;
    }
    publish(p->msg->header, r);
    const bool points_due = cfg_.points_rate > 0 ? p->input.stamp - last_points_stamp_ >= 1.0 / cfg_.points_rate
                                                 : r.keyframe;
    if (points_due && points_pub_.getNumSubscribers() > 0) {
      publishPoints(p->msg->header);
      last_points_stamp_ = p->input.stamp;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    if (restart_) continue;  // a frame of the old timeline
    stats_ = vo_->stats();
    last_ = r;
    worst_ms_ = std::max(worst_ms_, r.ms);
    trajectory_.push_back({p->input.stamp, r.odom_to_base});
  }
}

bool VoNode::start(double stamp) {
  std::unique_lock<std::mutex> lock(mutex_);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  if (cfg_.initial_pose == InitialPose::kGroundTruth && !groundTruthAt(stamp, &pose)) {
    drop("no initial pose");
    ROS_WARN_THROTTLE(5.0, "vo: frame at %.3f dropped: no ground_truth/odom within %.3f s of it for the start pose",
                      stamp, cfg_.initial_pose_tolerance);
    return false;
  }
  try {
    vo_ = std::make_unique<VisualOdometry>(camera_, vo_config_);
  } catch (const std::exception& e) {
    drop("odometry failed");
    ROS_ERROR_THROTTLE(5.0, "vo: cannot start the odometry: %s", e.what());
    return false;
  }
  vo_->setInitialPose(pose);
  started_ = true;  // onGroundTruth unsubscribes
  truth_.clear();
  lock.unlock();
  const Eigen::Vector3d t = pose.translation();
  ROS_INFO("vo: started at %.3f from (%.3f, %.3f, %.3f) in %s (%s)", stamp, t.x(), t.y(), t.z(),
           cfg_.odom_frame.c_str(), toString(cfg_.initial_pose).c_str());
  return true;
}

void VoNode::publish(const std_msgs::Header& header, const FrameResult& r) {
  nav_msgs::Odometry o;
  o.header.stamp = header.stamp;
  o.header.frame_id = cfg_.odom_frame;
  o.child_frame_id = cfg_.base_frame;
  const Eigen::Vector3d t = r.odom_to_base.translation();
  const Eigen::Quaterniond q(r.odom_to_base.linear());
  o.pose.pose.position.x = t.x(), o.pose.pose.position.y = t.y(), o.pose.pose.position.z = t.z();
  o.pose.pose.orientation.x = q.x(), o.pose.pose.orientation.y = q.y();
  o.pose.pose.orientation.z = q.z(), o.pose.pose.orientation.w = q.w();
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j) o.pose.covariance[6 * i + j] = r.covariance(i, j);
  o.twist.twist.linear.x = r.velocity.x(), o.twist.twist.linear.y = r.velocity.y();
  o.twist.twist.linear.z = r.velocity.z();
  o.twist.twist.angular.x = r.angular_velocity.x(), o.twist.twist.angular.y = r.angular_velocity.y();
  o.twist.twist.angular.z = r.angular_velocity.z();
  odom_pub_.publish(o);
  if (!cfg_.publish_tf) return;
  geometry_msgs::TransformStamped tf;
  tf.header = o.header;
  tf.child_frame_id = cfg_.base_frame;
  tf.transform.translation.x = t.x(), tf.transform.translation.y = t.y(), tf.transform.translation.z = t.z();
  tf.transform.rotation = o.pose.pose.orientation;
  tf_broadcaster_.sendTransform(tf);
}

void VoNode::publishPoints(const std_msgs::Header& header) {
  const std::vector<Eigen::Vector3d> points = vo_->localPoints();
  sensor_msgs::PointCloud2 m;
  m.header.stamp = header.stamp;
  m.header.frame_id = cfg_.odom_frame;
  m.height = 1;
  m.width = static_cast<uint32_t>(points.size());
  const char* names[3] = {"x", "y", "z"};
  for (uint32_t i = 0; i < 3; ++i) {
    sensor_msgs::PointField f;
    f.name = names[i];
    f.offset = 4 * i;
    f.datatype = sensor_msgs::PointField::FLOAT32;
    f.count = 1;
    m.fields.push_back(f);
  }
  m.is_bigendian = false;
  m.point_step = 12;
  m.row_step = m.point_step * m.width;
  m.is_dense = true;
  m.data.resize(m.row_step);
  for (size_t i = 0; i < points.size(); ++i) {
    const float xyz[3] = {static_cast<float>(points[i].x()), static_cast<float>(points[i].y()),
                          static_cast<float>(points[i].z())};
    std::memcpy(&m.data[12 * i], xyz, sizeof(xyz));
  }
  points_pub_.publish(m);
}

void VoNode::publishDiagnostics() {
  std::lock_guard<std::mutex> lock(mutex_);
  using diagnostic_msgs::DiagnosticStatus;
  DiagnosticStatus s;
  s.name = ros::this_node::getName() + ": odometry";
  s.hardware_id = "ssma_vo";
  uint64_t dropped = 0;
  for (const auto& d : dropped_) dropped += d.second;
  const bool new_drops = dropped > reported_dropped_;
  if (!started_) {
    s.level = images_ ? DiagnosticStatus::ERROR : DiagnosticStatus::WARN;
    s.message = images_ ? "no odometry: " + (last_drop_.empty() ? std::string("starting") : last_drop_) : "no images";
    if (!camera_info_error_.empty() && !have_camera_) s.message += " (" + camera_info_error_ + ")";
  } else if (stats_.frames == reported_frames_) {
    s.level = DiagnosticStatus::WARN;
    s.message = "no frames";
  } else {
    const bool good = last_.status == TrackStatus::kTracking || last_.status == TrackStatus::kStill;
    s.level = good && !new_drops ? DiagnosticStatus::OK : DiagnosticStatus::WARN;
    s.message = toString(last_.status);
    if (!last_.issue.empty()) s.message += ": " + last_.issue;
    if (new_drops) s.message += "; messages dropped (" + last_drop_ + ")";
  }
  reported_dropped_ = dropped;
  reported_frames_ = stats_.frames;
  s.values.push_back(kv("tracking state", started_ ? toString(last_.status) : "not started"));
  s.values.push_back(kv("frames", stats_.frames));
  s.values.push_back(kv("frames tracking", stats_.tracking));
  s.values.push_back(kv("frames still", stats_.still));
  s.values.push_back(kv("frames initializing", stats_.initializing));
  s.values.push_back(kv("lost frames", stats_.lost));
  s.values.push_back(kv("rejected frames", stats_.rejected));
  s.values.push_back(kv("keyframes", stats_.keyframes));
  s.values.push_back(kv("tracking losses", stats_.tracking_losses));
  s.values.push_back(kv("initialisations", stats_.initialisations));
  s.values.push_back(kv("starts beyond the wheels", stats_.starts_beyond_wheels));
  s.values.push_back(kv("frames held, wheels spinning", stats_.wheel_spin));
  s.values.push_back(kv("reinitialisations", std::max(0L, stats_.initialisations - 1)));
  s.values.push_back(kv("ms per frame mean", stats_.frames ? stats_.total_ms / stats_.frames : 0.0));
  s.values.push_back(kv("ms per frame max", worst_ms_));  // since the previous report
  worst_ms_ = 0.0;
  s.values.push_back(kv("tracked", last_.tracked));
  s.values.push_back(kv("inliers", last_.inliers));
  s.values.push_back(kv("ground points", last_.ground_points));
  s.values.push_back(kv("scale correction", last_.scale_correction));
  for (const auto& i : stats_.issues) s.values.push_back(kv("issue " + i.first, i.second));
  s.values.push_back(kv("images received", images_));
  s.values.push_back(kv("camera_info received", camera_infos_));
  s.values.push_back(kv("vehicle states received", states_));
  s.values.push_back(kv("imu messages received", imus_));
  s.values.push_back(kv("dropped", dropped));
  for (const auto& d : dropped_) s.values.push_back(kv("dropped " + d.first, d.second));
  if (!camera_info_error_.empty()) s.values.push_back(kv("camera_info refused", camera_info_error_));
  s.values.push_back(kv("time jumped back", time_jumps_));
  s.values.push_back(kv("camera height m", vo_config_.camera_height));
  s.values.push_back(kv("trajectory poses", trajectory_.size()));
  s.values.push_back(kv("trajectory write failures", trajectory_failures_));
  diagnostic_msgs::DiagnosticArray a;
  a.header.stamp = ros::Time::now();
  a.status.push_back(s);
  diag_pub_.publish(a);
}

void VoNode::writeTrajectory() {
  std::vector<StampedPose> poses;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (trajectory_.size() == trajectory_written_) return;
    poses = trajectory_;
  }
  std::string error;
  const bool ok = writeTumTrajectory(cfg_.trajectory_file, poses, &error);
  std::lock_guard<std::mutex> lock(mutex_);
  if (ok) {
    trajectory_written_ = poses.size();
  } else {
    ++trajectory_failures_;
    ROS_ERROR_THROTTLE(30.0, "vo: cannot write %s: %s", cfg_.trajectory_file.c_str(), error.c_str());
  }
}

}  // namespace ssma_vo
