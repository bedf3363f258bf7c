// ROS layer of the simulator: parameters -> SimulatorConfig, messages in and out.
#pragma once

#include <ros/ros.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <tf2_ros/transform_broadcaster.h>

#include <chrono>
#include <memory>
#include <string>

#include "ssma_msgs/DriveCommand.h"
#include "ssma_msgs/ResetVehicle.h"
#include "ssma_sim/simulator.h"
#include "ssma_sim/terrain_renderer.h"
#include <geometry_msgs/Twist.h>

namespace ssma_sim {

class SimNode {
 public:
  /// Reads and validates the private parameters; throws ConfigError naming a bad key.
  SimNode(ros::NodeHandle& nh, ros::NodeHandle& pnh);
  /// Steps the simulation until ROS shuts down or `stop_after` s of sim time have passed.
  void run();

 private:
  void publishStatic();
  void publishClock();
  void publishImu();
  void publishState();
  void publishOdom();
  void publishGps();
  void publishCamera();
  void publishDiagnostics();
  void writeStats() const;
  void onDriveCommand(const ssma_msgs::DriveCommand::ConstPtr& msg);
  void onTwist(const geometry_msgs::Twist::ConstPtr& msg);
  bool onReset(ssma_msgs::ResetVehicle::Request& req, ssma_msgs::ResetVehicle::Response& res);
  ros::Time now() const { return ros::Time(sim_->time()); }
  double wallSeconds() const;

  std::unique_ptr<Simulator> sim_;
  std::unique_ptr<TerrainRenderer> renderer_;
  std::string ground_truth_dir_, stats_file_;
  ros::Publisher clock_pub_, imu_pub_, state_pub_, gps_pub_, image_pub_, info_pub_, odom_pub_;
  ros::Publisher terrain_pub_, terrain_type_pub_, terrain_display_pub_, marker_pub_, diag_pub_;
  ros::Subscriber drive_sub_, twist_sub_;
  ros::ServiceServer reset_srv_;
  tf2_ros::TransformBroadcaster tf_;
  tf2_ros::StaticTransformBroadcaster static_tf_;
  std::chrono::steady_clock::time_point wall_start_;
  uint64_t camera_frames_ = 0;
  uint64_t rejected_commands_ = 0;
  // Lockstep (SimConfig::lockstep): sim time of the newest valid stamped DriveCommand
  // (negative: none yet, or the driver timed out and lockstep waits for it to return).
  double last_command_stamp_ = -1.0;
  uint64_t lockstep_waits_ = 0;     //!< clock ticks that waited for a command
  uint64_t lockstep_timeouts_ = 0;  //!< waits that gave up after lockstep_timeout
  void waitForDriver();
  uint64_t resets_ = 0;
  double render_ms_total_ = 0.0;
  double last_diag_wall_ = 0.0;
  double last_diag_sim_ = 0.0;
  double rtf_recent_ = 0.0;
  std::vector<uint8_t> rgb_;
};

}  // namespace ssma_sim
