#include "sim_ros.h"

#include <diagnostic_msgs/DiagnosticArray.h>
#include <nav_msgs/OccupancyGrid.h>
#include <nav_msgs/Odometry.h>
#include <rosgraph_msgs/Clock.h>
#include <ros/callback_queue.h>
#include <ros/master.h>
#include <ros/network.h>
#include <xmlrpcpp/XmlRpcClient.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/NavSatFix.h>
#include <tf2_msgs/TFMessage.h>
#include <visualization_msgs/Marker.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>

#include "ssma_msgs/VehicleState.h"
#include "ssma_sim/config_loader.h"
#include "ssma_sim/ground_truth_io.h"
#include "ssma_config/xmlrpc_yaml.h"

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

SimNode::SimNode(ros::NodeHandle& nh, ros::NodeHandle& pnh) {
  XmlRpc::XmlRpcValue params;
  YAML::Node root(YAML::NodeType::Map);
  if (pnh.getParam("", params)) root = ssma_config::xmlRpcToYaml(params);
  const SimulatorConfig config = loadSimulatorConfig(root);
  pnh.param<std::string>("ground_truth_dir", ground_truth_dir_, "");
  pnh.param<std::string>("stats_file", stats_file_, "");
  pnh.param<std::string>("bag", bag_path_, "");
  std::string bag_compression;
  pnh.param<std::string>("bag_compression", bag_compression, "lz4");
  if (bag_compression != "lz4" && bag_compression != "none")
    throw ConfigError("bag_compression: expected lz4 or none, got '" + bag_compression + "'");
  const double lockstep_steps = config.sim.lockstep * config.sim.physics_rate;
  lockstep_steps_ = static_cast<uint64_t>(std::llround(lockstep_steps));
  if (config.sim.lockstep > 0.0 && (lockstep_steps_ == 0 || std::abs(lockstep_steps - lockstep_steps_) > 1e-6))
    throw ConfigError("lockstep: must be a whole number of physics steps (1/physics_rate s), got " +
                      std::to_string(config.sim.lockstep));

  sim_ = std::make_unique<Simulator>(config);
  const World& w = sim_->world();
  ROS_INFO("sim: world seed %lu, %dx%d samples at %.2f m, %zu patches, %zu obstacles, fingerprint %016lx",
           static_cast<unsigned long>(w.seed), w.nx, w.ny, w.resolution, w.patches.size(), w.obstacles.size(),
           static_cast<unsigned long>(w.fingerprint()));
  if (config.sensors.camera.enabled) {
    renderer_ = std::make_unique<TerrainRenderer>(w, sim_->camera());
  }
  if (!ground_truth_dir_.empty()) saveGroundTruth(w, ground_truth_dir_);
  if (!bag_path_.empty()) bag_ = std::make_unique<BagRecorder>(bag_path_, bag_compression == "lz4", ros::this_node::getName());

  // Queues of ~20 s of sim time (2 s for images): at 12x real time a 100-message queue
  // is 80 ms of wall time, and a rosbag starved that long on a loaded machine lost a
  // fifth of the IMU messages of a drive (the labeler then misses its windows).
  clock_pub_ = nh.advertise<rosgraph_msgs::Clock>("/clock", 100);
  imu_pub_ = nh.advertise<sensor_msgs::Imu>("imu/data", 2000);
  state_pub_ = nh.advertise<ssma_msgs::VehicleState>("vehicle/state", 1000);
  gps_pub_ = nh.advertise<sensor_msgs::NavSatFix>("gps/fix", 100);
  image_pub_ = nh.advertise<sensor_msgs::Image>("camera/image_raw", 20);
  info_pub_ = nh.advertise<sensor_msgs::CameraInfo>("camera/camera_info", 20);
  odom_pub_ = nh.advertise<nav_msgs::Odometry>("ground_truth/odom", 1000);
  terrain_pub_ = nh.advertise<nav_msgs::OccupancyGrid>("ground_truth/terrain", 1, true);
  terrain_type_pub_ = nh.advertise<nav_msgs::OccupancyGrid>("ground_truth/terrain_type", 1, true);
  terrain_display_pub_ = nh.advertise<nav_msgs::OccupancyGrid>("ground_truth/terrain_display", 1, true);
  marker_pub_ = nh.advertise<visualization_msgs::Marker>("vehicle/marker", 2);
  diag_pub_ = nh.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  drive_sub_ = nh.subscribe("cmd_drive", 10, &SimNode::onDriveCommand, this, ros::TransportHints().tcpNoDelay());
  twist_sub_ = nh.subscribe("cmd_vel", 10, &SimNode::onTwist, this, ros::TransportHints().tcpNoDelay());
  ros::AdvertiseServiceOptions reset_options = ros::AdvertiseServiceOptions::create<ssma_msgs::ResetVehicle>(
      "reset_vehicle",
      [this](ssma_msgs::ResetVehicle::Request& req, ssma_msgs::ResetVehicle::Response& res) {
        return onReset(req, res);
      },
      ros::VoidPtr(), &reset_queue_);
  reset_srv_ = pnh.advertiseService(reset_options);
  reset_spinner_ = std::make_unique<ros::AsyncSpinner>(1, &reset_queue_);
  reset_spinner_->start();
}

double SimNode::wallSeconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start_).count();
}

void SimNode::run() {
  const SimConfig& sc = sim_->config().sim;
  wall_start_ = std::chrono::steady_clock::now();
  publishClock();
  publishStatic();
  if (lockstep_steps_ > 0) {
    waitForDriverReady();
    wall_start_ = std::chrono::steady_clock::now();
  }
  while (ros::ok()) {
    const SensorEvents ev = sim_->step();
    if (ev.clock) publishClock();
    if (ev.imu) publishImu();
    if (ev.state) publishState();
    if (ev.odom) publishOdom();
    if (ev.gps) publishGps();
    if (ev.camera && renderer_) publishCamera();
    if (sim_->steps() % static_cast<uint64_t>(sc.physics_rate) == 0) publishDiagnostics();
    // Commands are taken after the sensors of the instant are out: a driver's command for
    // this instant is computed from them, and it acts from this step on.
    if (ev.clock || lockstepTick()) {
      ros::spinOnce();
      applyDueCommands();
      if (lockstepTick()) waitForDriver();
    }
    if (ev.clock && sc.real_time_factor > 0.0) {
      const double ahead = sim_->time() / sc.real_time_factor - wallSeconds();
      if (ahead > 0) std::this_thread::sleep_for(std::chrono::duration<double>(ahead));
    }
    if (sc.stop_after > 0.0 && sim_->time() >= sc.stop_after) {
      ROS_INFO("sim: stop_after %.1f s of sim time reached (%.1f s wall)", sc.stop_after, wallSeconds());
      break;
    }
  }
  {
    std::lock_guard<std::mutex> lock(reset_mutex_);
    stopping_ = true;  // a reset still waiting is answered "failed"
  }
  reset_done_.notify_all();
  reset_spinner_->stop();
  if (bag_) {
    bag_->close();
    ROS_INFO("sim: bag %s written", bag_->path().c_str());
  }
  writeStats();
}

void SimNode::waitForDriverReady() {
  // The drive must start at the same sim time whatever the load: the clock stays at 0 until
  // the driver says it is ready (a DriveCommand stamped 0, sent once it is subscribed to
  // what it needs), or lockstep_start_timeout s of wall time have passed.
  const SimConfig& sc = sim_->config().sim;
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::duration<double>(sc.lockstep_start_timeout);
  while (ros::ok() && !driver_engaged_ && std::chrono::steady_clock::now() < give_up)
    ros::getGlobalCallbackQueue()->callAvailable(ros::WallDuration(0.01));
  started_with_driver_ = driver_engaged_;
  if (!driver_engaged_)
    ROS_WARN("sim: lockstep: no driver ready after %.0f s of wall time: starting without one (this run will not "
             "repeat exactly)",
             sc.lockstep_start_timeout);
}

void SimNode::serviceResets() {
  std::lock_guard<std::mutex> lock(reset_mutex_);
  if (reset_requests_.empty()) return;
  const double now_s = sim_->time();
  bool any = false;
  for (ResetRequest* r : reset_requests_) {
    if (r->acts_at > now_s + 1e-9) continue;  // its tick's command acts later
    if (r->acts_at >= 0.0 && r->acts_at < now_s - 1e-9) {
      ++late_resets_;  // a driver not in step with the sim: counted, done now
      ROS_WARN("sim: a reset for %.3f s arrived at %.3f s (this run will not repeat exactly)", r->acts_at, now_s);
    }
    std::string message;
    r->res->success = sim_->reset(r->req->random, r->req->x, r->req->y, r->req->yaw, &message);
    r->res->message = message;
    const Eigen::Isometry3d T = sim_->vehicle().pose();
    r->res->x = T.translation().x();
    r->res->y = T.translation().y();
    r->res->z = T.translation().z();
    r->res->yaw = std::atan2(T.linear()(1, 0), T.linear()(0, 0));
    if (r->res->success) ++resets_;
    r->done = any = true;
  }
  if (!any) return;
  reset_requests_.erase(std::remove_if(reset_requests_.begin(), reset_requests_.end(),
                                       [](const ResetRequest* r) { return r->done; }),
                        reset_requests_.end());
  reset_done_.notify_all();
}

void SimNode::applyDueCommands() {
  serviceResets();
  // In lockstep a command acts one period after its stamp (see waitForDriver). It goes into
  // the bag when it acts: whether a command still on its way when the run stops arrived in
  // time is the machine's timing, not the run's.
  const double now_s = sim_->time() + 1e-9;
  while (!pending_commands_.empty() && pending_commands_.front().acts_at <= now_s) {
    sim_->command(pending_commands_.front().command);
    record(drive_sub_.getTopic(), pending_commands_.front().message);
    pending_commands_.pop_front();
  }
}

void SimNode::waitForDriver() {
  // Strict lockstep: at each control tick the sim holds until it has the driver's command
  // that acts now, the one stamped a period ago, however long the driver takes, so that a
  // loaded machine changes how long a run takes but not what happens in it (the period of
  // actuation delay lets the driver compute while the sim simulates). It stops waiting
  // only when the driver is gone (its publisher disconnected, or, every second of waiting,
  // its node no longer answers on its XML-RPC port: a process killed with SIGKILL stays
  // registered and roscpp keeps its link, retrying; the watchdog then brakes the vehicle) or
  // silent for lockstep_timeout s of wall time; both are counted, and such a run does not
  // repeat exactly.
  if (!driver_engaged_) return;
  const double tick = sim_->time() - sim_->config().sim.lockstep - 1e-9;
  if (last_command_stamp_ >= tick) return;
  ++lockstep_waits_;
  const auto give_up = std::chrono::steady_clock::now() +
                       std::chrono::duration<double>(sim_->config().sim.lockstep_timeout);
  auto next_probe = std::chrono::steady_clock::now() + std::chrono::seconds(1);
  while (ros::ok() && last_command_stamp_ < tick) {
    bool gone = drive_sub_.getNumPublishers() == 0;
    if (!gone && std::chrono::steady_clock::now() > next_probe) {
      gone = !driverAnswers();
      next_probe = std::chrono::steady_clock::now() + std::chrono::seconds(1);
    }
    if (gone) {
      ++driver_losses_;
      driver_engaged_ = false;
      ROS_WARN("sim: lockstep: the driver is gone at %.2f s (its cmd_drive publisher disconnected, or its node "
               "no longer answers): running on without it",
               sim_->time());
      return;
    }
    if (std::chrono::steady_clock::now() > give_up) {
      ++lockstep_timeouts_;
      driver_engaged_ = false;
      ROS_WARN("sim: lockstep: no DriveCommand for %.2f s after %.1f s of wall time: running on until the next one",
               sim_->time(), sim_->config().sim.lockstep_timeout);
      return;
    }
    ros::getGlobalCallbackQueue()->callAvailable(ros::WallDuration(0.01));
    applyDueCommands();
  }
}

bool SimNode::driverAnswers() const {
  if (driver_name_.empty()) return true;  // not known yet: no reason to think it is gone
  XmlRpc::XmlRpcValue args, result, payload;
  args[0] = ros::this_node::getName();
  args[1] = driver_name_;
  if (!ros::master::execute("lookupNode", args, result, payload, false)) return false;  // unregistered
  std::string host;
  uint32_t port = 0;
  if (!ros::network::splitURI(static_cast<std::string>(payload), host, port)) return true;
  XmlRpc::XmlRpcClient client(host.c_str(), static_cast<int>(port), "/");
  XmlRpc::XmlRpcValue ping, pid;
  ping[0] = ros::this_node::getName();
  const bool answered = client.execute("getPid", ping, pid);
  client.close();
  return answered;
}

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

void SimNode::writeStats() const {
  if (stats_file_.empty()) return;
  const double wall = wallSeconds();
  const std::filesystem::path path(stats_file_);
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  const std::string tmp = stats_file_ + ".tmp";
  {
    std::ofstream out(tmp);
    out << "{\"real_time_factor\": " << (wall > 0 ? sim_->time() / wall : 0.0) << ", \"sim_time_s\": " << sim_->time()
        << ", \"wall_time_s\": " << wall << ", \"camera_frames\": " << camera_frames_
        << ", \"physics_steps\": " << sim_->steps() << ", \"render_ms_mean\": "
        << (camera_frames_ ? render_ms_total_ / camera_frames_ : 0.0) << ", \"rejected_commands\": "
        << rejected_commands_ << ", \"resets\": " << resets_ << ", \"seed\": " << sim_->world().seed;
    // Lockstep: a run repeats exactly when it started with its driver and never ran on
    // without it.
    const bool lockstep = lockstep_steps_ > 0;
    out << ", \"lockstep\": {\"period_s\": " << sim_->config().sim.lockstep
        << ", \"started_with_driver\": " << (started_with_driver_ ? "true" : "false")
        << ", \"waits\": " << lockstep_waits_ << ", \"timeouts\": " << lockstep_timeouts_
        << ", \"driver_losses\": " << driver_losses_ << ", \"late_resets\": " << late_resets_
        << ", \"reproducible\": "
        << (lockstep && started_with_driver_ && lockstep_timeouts_ == 0 && driver_losses_ == 0 && late_resets_ == 0
                ? "true"
                : "false")
        << "}";
    out << ", \"bag\": ";
    if (bag_path_.empty())
      out << "null";
    else
      out << "\"" << std::filesystem::path(bag_path_).filename().string() << "\"";
    out << ", \"published\": {";
    bool first = true;
    for (const auto& [topic, n] : published_) {
      out << (first ? "" : ", ") << "\"" << topic << "\": " << n;
      first = false;
    }
    out << "}}\n";
  }
  std::filesystem::rename(tmp, stats_file_);
}

void SimNode::onDriveCommand(const ros::MessageEvent<const ssma_msgs::DriveCommand>& event) {
  const ssma_msgs::DriveCommand::ConstPtr msg = event.getMessage();
  DriveCommand c;
  c.mode = msg->mode == ssma_msgs::DriveCommand::RAW ? DriveCommand::Raw : DriveCommand::Speed;
  if (msg->mode > ssma_msgs::DriveCommand::RAW) c.mode = static_cast<DriveCommand::Mode>(msg->mode);
  c.speed = msg->speed;
  c.steering = msg->steering_angle;
  c.accelerator = msg->accelerator;
  c.direction = msg->direction;
  c.brake = msg->brake;
  if (!c.valid()) {
    record(drive_sub_.getTopic(), *msg);
    ++rejected_commands_;
    ROS_WARN_THROTTLE(5.0, "sim: dropped an invalid DriveCommand (NaN/inf or out of range); %lu so far",
                      static_cast<unsigned long>(rejected_commands_));
    return;
  }
  driver_name_ = event.getPublisherName();
  // A driver engages lockstep with its first command: the ready message (stamped 0) or,
  // after a restart, whatever it sends first.
  const double stamp = msg->header.stamp.toSec();
  if (lockstep_steps_ == 0 || msg->header.stamp.isZero()) {
    sim_->command(c);
    record(drive_sub_.getTopic(), *msg);
  } else {
    pending_commands_.push_back({stamp + sim_->config().sim.lockstep, c, *msg});  // it acts a period on
    applyDueCommands();
  }
  if (lockstep_steps_ > 0 && (driver_engaged_ || msg->header.stamp.isZero())) {
    // The ready message stands for the command of tick 0: the first tick waits for nothing else.
    driver_engaged_ = true;
    last_command_stamp_ = std::max(last_command_stamp_, stamp);
  }
}

void SimNode::onTwist(const geometry_msgs::Twist::ConstPtr& msg) {
  DriveCommand c;
  c.mode = DriveCommand::Speed;
  c.speed = msg->linear.x;
  const double wb = sim_->vehicle().config().wheelbase;
  c.steering = std::abs(msg->linear.x) > 0.05 ? std::atan(wb * msg->angular.z / msg->linear.x) : 0.0;
  if (!std::isfinite(msg->angular.z)) c.steering = NAN;
  record(twist_sub_.getTopic(), *msg);
  if (!sim_->command(c)) {
    ++rejected_commands_;
    ROS_WARN_THROTTLE(5.0, "sim: dropped an invalid Twist on cmd_vel");
  }
}

bool SimNode::onReset(ssma_msgs::ResetVehicle::Request& req, ssma_msgs::ResetVehicle::Response& res) {
  // Lockstep: a reset stamped with a control tick happens when that tick's command acts, the
  // instant the sim waits for that command at (the driver sends it only once answered).
  const double period = sim_->config().sim.lockstep;
  ResetRequest r{&req, &res, (lockstep_steps_ > 0 && !req.stamp.isZero()) ? req.stamp.toSec() + period : -1.0};
  std::unique_lock<std::mutex> lock(reset_mutex_);
  reset_requests_.push_back(&r);
  reset_done_.wait(lock, [&] { return r.done || stopping_; });
  if (!r.done) {
    reset_requests_.erase(std::remove(reset_requests_.begin(), reset_requests_.end(), &r), reset_requests_.end());
    return false;
  }
  return true;
}

}  // namespace ssma_sim
