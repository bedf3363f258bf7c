// SimNode (sim_ros.h), part 1 of 3: parameters -> SimulatorConfig, publishers and services,
// the main loop and the stats file. The messages it publishes are in sim_ros_publish.cpp;
// commands, resets and the lockstep handshake with the driver in sim_ros_lockstep.cpp.
#include "sim_ros.h"

#include <diagnostic_msgs/DiagnosticArray.h>
#include <nav_msgs/OccupancyGrid.h>
#include <nav_msgs/Odometry.h>
#include <rosgraph_msgs/Clock.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/NavSatFix.h>
#include <visualization_msgs/Marker.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>

#include "ssma_msgs/VehicleState.h"
#include "ssma_sim/config_loader.h"
#include "ssma_sim/ground_truth_io.h"
#include "ssma_config/xmlrpc_yaml.h"

namespace ssma_sim {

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
  rtf_ = config.sim.real_time_factor;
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
  // 100 frames (10 s at 10 Hz, 23 MB at 320x240): a subscriber in lockstep with the sim (ssma
  // navigate's camera chain) may be that far behind, and must lose none.
  image_pub_ = nh.advertise<sensor_msgs::Image>("camera/image_raw", 100);
  info_pub_ = nh.advertise<sensor_msgs::CameraInfo>("camera/camera_info", 100);
  odom_pub_ = nh.advertise<nav_msgs::Odometry>("ground_truth/odom", 1000);
  terrain_pub_ = nh.advertise<nav_msgs::OccupancyGrid>("ground_truth/terrain", 1, true);
  terrain_type_pub_ = nh.advertise<nav_msgs::OccupancyGrid>("ground_truth/terrain_type", 1, true);
  terrain_display_pub_ = nh.advertise<nav_msgs::OccupancyGrid>("ground_truth/terrain_display", 1, true);
  marker_pub_ = nh.advertise<visualization_msgs::Marker>("vehicle/marker", 2);
  diag_pub_ = nh.advertise<diagnostic_msgs::DiagnosticArray>("/diagnostics", 10);
  drive_sub_ = nh.subscribe("cmd_drive", 10, &SimNode::onDriveCommand, this, ros::TransportHints().tcpNoDelay());
  twist_sub_ = nh.subscribe("cmd_vel", 10, &SimNode::onTwist, this, ros::TransportHints().tcpNoDelay());
  // E.g. an rviz snapshot's throttle released once it is taken (snapshot_node.py).
  rtf_sub_ = pnh.subscribe("set_real_time_factor", 2, &SimNode::onRealTimeFactor, this);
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

void SimNode::onRealTimeFactor(const std_msgs::Float64::ConstPtr& msg) {
  // Runs on the sim's thread (ros::spinOnce in run()).
  if (!std::isfinite(msg->data) || msg->data < 0.0) {
    ++bad_rtf_;
    ROS_WARN("sim: set_real_time_factor %g refused (a finite factor >= 0; 0: as fast as it runs)", msg->data);
    return;
  }
  rtf_ = msg->data;
  rtf_sim0_ = sim_->time();
  rtf_wall0_ = wallSeconds();
  ROS_INFO("sim: real-time factor %g from %.2f s of sim time", rtf_, rtf_sim0_);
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
  rtf_sim0_ = sim_->time();  // the factor counts from here (wall_start_)
  rtf_wall0_ = wallSeconds();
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
    if (ev.clock && rtf_ > 0.0) {
      const double ahead = (sim_->time() - rtf_sim0_) / rtf_ - (wallSeconds() - rtf_wall0_);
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

}  // namespace ssma_sim
