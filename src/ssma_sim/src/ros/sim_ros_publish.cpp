// SimNode (sim_ros.h), part 3 of 3: the messages it publishes (clock, transforms, ground
// truth, IMU, vehicle state, odometry, GPS, camera, diagnostics).
#include "sim_ros.h"

#include <diagnostic_msgs/DiagnosticArray.h>
#include <nav_msgs/OccupancyGrid.h>
#include <nav_msgs/Odometry.h>
#include <rosgraph_msgs/Clock.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/NavSatFix.h>
#include <tf2_msgs/TFMessage.h>
#include <visualization_msgs/Marker.h>

#include <algorithm>
#include <cmath>

#include "ssma_msgs/VehicleState.h"

namespace ssma_sim {

namespace {

geometry_msgs::Transform toTransform(const Eigen::Isometry3d& t) {
  geometry_msgs::Transform m;
  m.translation.x = t.translation().x();
  m.translation.y = t.translation().y();
  m.translation.z = t.translation().z();
  const Eigen::Quaterniond q(t.linear());
  m.rotation.x = q.x();
  m.rotation.y = q.y();
  m.rotation.z = q.z();
  m.rotation.w = q.w();
  return m;
}

geometry_msgs::TransformStamped stamped(const Eigen::Isometry3d& t, const std::string& parent,
                                        const std::string& child, const ros::Time& stamp) {
  geometry_msgs::TransformStamped m;
  m.header.stamp = stamp;
  m.header.frame_id = parent;
  m.child_frame_id = child;
  m.transform = toTransform(t);
  return m;
}

const char* kWheelFrames[4] = {"wheel_front_left", "wheel_front_right", "wheel_rear_left", "wheel_rear_right"};

}  // namespace

void SimNode::publishClock() {
  rosgraph_msgs::Clock c;
  c.clock = now();
  emit(clock_pub_, c);
}

void SimNode::publishStatic() {
  const ros::Time t = now();
  std::vector<geometry_msgs::TransformStamped> tfs;
  tfs.push_back(stamped(Eigen::Isometry3d::Identity(), "map", "odom", t));
  tfs.push_back(stamped(sim_->baseToImu(), "base_link", "imu_link", t));
  tfs.push_back(stamped(sim_->camera().baseToCameraLink(), "base_link", "camera_link", t));
  tfs.push_back(stamped(CameraModel::linkToOptical(), "camera_link", "camera_optical_frame", t));
  static_tf_.sendTransform(tfs);
  tf2_msgs::TFMessage static_msg;
  static_msg.transforms = tfs;
  record("/tf_static", static_msg, true);

  const World& w = sim_->world();
  nav_msgs::OccupancyGrid grid;
  grid.header.stamp = t;
  grid.header.frame_id = "map";
  grid.info.map_load_time = t;
  grid.info.resolution = static_cast<float>(w.resolution);
  grid.info.width = w.nx;
  grid.info.height = w.ny;
  grid.info.origin.position.x = w.origin_x - 0.5 * w.resolution;
  grid.info.origin.position.y = w.origin_y - 0.5 * w.resolution;
  grid.info.origin.orientation.w = 1.0;
  grid.data = w.classGrid();
  emit(terrain_pub_, grid, true);
  grid.data = w.typeGrid();
  emit(terrain_type_pub_, grid, true);
  // For rviz's costmap colour scheme: low red-ish, medium mid, high blue-ish, obstacles lethal.
  grid.data = w.classGrid();
  for (int8_t& v : grid.data) v = v == 0 ? 90 : (v == 1 ? 50 : (v == 2 ? 10 : 100));
  emit(terrain_display_pub_, grid, true);
}

void SimNode::sendTransforms(const std::vector<geometry_msgs::TransformStamped>& tfs) {
  tf_.sendTransform(tfs);
  tf2_msgs::TFMessage m;
  m.transforms = tfs;
  record("/tf", m);
}

void SimNode::publishImu() {
  const ImuSample& s = sim_->imu();
  const ImuConfig& c = sim_->config().sensors.imu;
  sensor_msgs::Imu m;
  m.header.stamp = now();
  m.header.frame_id = "imu_link";
  m.orientation.x = s.orientation.x();
  m.orientation.y = s.orientation.y();
  m.orientation.z = s.orientation.z();
  m.orientation.w = s.orientation.w();
  m.angular_velocity.x = s.angular_velocity.x();
  m.angular_velocity.y = s.angular_velocity.y();
  m.angular_velocity.z = s.angular_velocity.z();
  m.linear_acceleration.x = s.linear_acceleration.x();
  m.linear_acceleration.y = s.linear_acceleration.y();
  m.linear_acceleration.z = s.linear_acceleration.z();
  const double ga = c.accel_noise * c.accel_noise + c.accel_bias * c.accel_bias;
  const double gg = c.gyro_noise * c.gyro_noise + c.gyro_bias * c.gyro_bias;
  for (int i = 0; i < 3; ++i) {
    m.orientation_covariance[4 * i] = 1e-4;
    m.angular_velocity_covariance[4 * i] = gg;
    m.linear_acceleration_covariance[4 * i] = ga;
  }
  emit(imu_pub_, m);
}

void SimNode::publishState() {
  const VehicleStateSample s = sim_->vehicleState();
  ssma_msgs::VehicleState m;
  m.header.stamp = now();
  m.header.frame_id = "base_link";
  m.motor_torque = s.motor_torque;
  m.motor_current = s.motor_current;
  m.battery_voltage = s.battery_voltage;
  m.motor_speed = s.motor_speed;
  m.accelerator = s.accelerator;
  m.direction = static_cast<int8_t>(s.direction);
  m.brake = s.brake;
  m.steering_angle = s.steering;
  m.speed = s.speed;
  for (int i = 0; i < 4; ++i) {
    m.wheel_rpm[i] = s.wheel_rpm[i];
    m.suspension_travel[i] = s.travel[i];
    m.wheel_slip[i] = s.slip[i];
    m.sinkage[i] = s.sinkage[i];
    m.wheel_contact[i] = s.contact[i];
  }
  emit(state_pub_, m);
}

void SimNode::publishOdom() {
  const RaycastVehicle& v = sim_->vehicle();
  const Eigen::Isometry3d T = v.pose();
  const ros::Time t = now();
  nav_msgs::Odometry o;
  o.header.stamp = t;
  o.header.frame_id = "odom";
  o.child_frame_id = "base_link";
  const geometry_msgs::Transform tr = toTransform(T);
  o.pose.pose.position.x = tr.translation.x;
  o.pose.pose.position.y = tr.translation.y;
  o.pose.pose.position.z = tr.translation.z;
  o.pose.pose.orientation = tr.rotation;
  // Twist in the child frame (nav_msgs/Odometry convention).
  const Eigen::Vector3d lin = T.linear().transpose() * v.linearVelocity();
  const Eigen::Vector3d ang = T.linear().transpose() * v.angularVelocity();
  o.twist.twist.linear.x = lin.x();
  o.twist.twist.linear.y = lin.y();
  o.twist.twist.linear.z = lin.z();
  o.twist.twist.angular.x = ang.x();
  o.twist.twist.angular.y = ang.y();
  o.twist.twist.angular.z = ang.z();
  emit(odom_pub_, o);

  std::vector<geometry_msgs::TransformStamped> tfs;
  if (sim_->config().sim.publish_ground_truth_tf) tfs.push_back(stamped(T, "odom", "base_link", t));
  for (int i = 0; i < 4; ++i) {
    const WheelState& w = v.wheels()[i];
    Eigen::Isometry3d wt = Eigen::Isometry3d::Identity();
    wt.translation() = v.hardpoint(i) - Eigen::Vector3d(0, 0, v.config().suspension_travel - w.travel);
    wt.linear() = (Eigen::AngleAxisd(w.steer, Eigen::Vector3d::UnitZ())).toRotationMatrix();
    tfs.push_back(stamped(wt, "base_link", kWheelFrames[i], t));
  }
  sendTransforms(tfs);

  if (sim_->steps() % static_cast<uint64_t>(sim_->config().sim.physics_rate) == 0) {
    visualization_msgs::Marker mk;
    mk.header.stamp = t;
    mk.header.frame_id = "base_link";
    mk.ns = "vehicle";
    mk.type = visualization_msgs::Marker::CUBE;
    const VehicleConfig& vc = v.config();
    mk.pose.position.z = vc.ground_clearance - vc.wheel_radius + 0.5 * vc.body_height;
    mk.pose.orientation.w = 1.0;
    mk.scale.x = vc.length;
    mk.scale.y = vc.width;
    mk.scale.z = vc.body_height;
    mk.color.r = 1.0f;
    mk.color.g = 0.5f;
    mk.color.b = 0.0f;
    mk.color.a = 1.0f;
    emit(marker_pub_, mk);
  }
}

void SimNode::publishGps() {
  const GpsFix f = sim_->gpsFix();
  sensor_msgs::NavSatFix m;
  m.header.stamp = now();
  m.header.frame_id = "base_link";
  m.status.status = sensor_msgs::NavSatStatus::STATUS_FIX;
  m.status.service = sensor_msgs::NavSatStatus::SERVICE_GPS;
  m.latitude = f.latitude;
  m.longitude = f.longitude;
  m.altitude = f.altitude;
  m.position_covariance[0] = m.position_covariance[4] = f.horizontal_sigma * f.horizontal_sigma;
  m.position_covariance[8] = 4.0 * f.horizontal_sigma * f.horizontal_sigma;
  m.position_covariance_type = sensor_msgs::NavSatFix::COVARIANCE_TYPE_DIAGONAL_KNOWN;
  emit(gps_pub_, m);
}

void SimNode::publishCamera() {
  // Tyre tracks on deformable ground show up in the next frames.
  for (const WheelState& w : sim_->vehicle().wheels())
    if (w.contact && w.sinkage > 0.005)
      renderer_->addTireMark(w.contact_point.x(), w.contact_point.y(), 0.5 * sim_->vehicle().config().wheel_width,
                             static_cast<float>(std::min(1.0, w.sinkage / 0.05)));
  const auto t0 = std::chrono::steady_clock::now();
  renderer_->render(sim_->cameraPose(), &rgb_);
  render_ms_total_ += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  ++camera_frames_;
  const CameraModel& cam = sim_->camera();
  const ros::Time t = now();
  sensor_msgs::Image img;
  img.header.stamp = t;
  img.header.frame_id = "camera_optical_frame";
  img.width = cam.config().width;
  img.height = cam.config().height;
  img.encoding = "rgb8";
  img.step = img.width * 3;
  img.data = rgb_;
  emit(image_pub_, img);
  sensor_msgs::CameraInfo info;
  info.header = img.header;
  info.width = img.width;
  info.height = img.height;
  info.distortion_model = "plumb_bob";
  info.D.assign(5, 0.0);
  const Eigen::Matrix3d K = cam.K();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      info.K[3 * r + c] = K(r, c);
      info.P[4 * r + c] = K(r, c);
    }
  info.R[0] = info.R[4] = info.R[8] = 1.0;
  emit(info_pub_, info);
}

void SimNode::publishDiagnostics() {
  const double wall = wallSeconds();
  if (wall > last_diag_wall_) rtf_recent_ = (sim_->time() - last_diag_sim_) / (wall - last_diag_wall_);
  last_diag_wall_ = wall;
  last_diag_sim_ = sim_->time();
  diagnostic_msgs::DiagnosticArray a;
  a.header.stamp = now();
  diagnostic_msgs::DiagnosticStatus s;
  s.name = "ssma_sim: simulator";
  s.hardware_id = "tracer_x_sim";
  s.level = rejected_commands_ > 0 ? diagnostic_msgs::DiagnosticStatus::WARN : diagnostic_msgs::DiagnosticStatus::OK;
  s.message = sim_->watchdogActive() ? "no command: braking" : "running";
  auto kv = [&](const std::string& k, const std::string& v) {
    diagnostic_msgs::KeyValue x;
    x.key = k;
    x.value = v;
    s.values.push_back(x);
  };
  kv("sim_time_s", std::to_string(sim_->time()));
  kv("real_time_factor", std::to_string(rtf_recent_));
  kv("real_time_factor_set", std::to_string(rtf_));
  kv("refused_real_time_factors", std::to_string(bad_rtf_));
  kv("physics_steps", std::to_string(sim_->steps()));
  kv("camera_frames", std::to_string(camera_frames_));
  kv("render_ms_mean", std::to_string(camera_frames_ ? render_ms_total_ / camera_frames_ : 0.0));
  kv("rejected_commands", std::to_string(rejected_commands_));
  kv("lockstep_waits", std::to_string(lockstep_waits_));
  kv("lockstep_timeouts", std::to_string(lockstep_timeouts_));
  kv("driver_losses", std::to_string(driver_losses_));
  kv("late_resets", std::to_string(late_resets_));
  kv("driver_engaged", driver_engaged_ ? "true" : "false");
  kv("resets", std::to_string(resets_));
  kv("watchdog_braking", sim_->watchdogActive() ? "true" : "false");
  a.status.push_back(s);
  emit(diag_pub_, a);
}

}  // namespace ssma_sim
