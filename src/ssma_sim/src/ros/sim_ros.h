// ROS layer of the simulator: parameters -> SimulatorConfig, messages in and out.
#pragma once

#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <tf2_ros/transform_broadcaster.h>

#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "ssma_msgs/DriveCommand.h"
#include "ssma_msgs/ResetVehicle.h"
#include "ssma_sim/simulator.h"
#include "ssma_sim/terrain_renderer.h"
#include "bag_recorder.h"
#include <geometry_msgs/Twist.h>
#include <std_msgs/Float64.h>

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
  /// Publishes `msg` on `pub`, counts it and, when recording, writes it to the bag.
  template <class M>
  void emit(ros::Publisher& pub, const M& msg, bool latched = false) {
    pub.publish(msg);
    record(pub.getTopic(), msg, latched);
  }
  /// Counts a message of `topic` as published and writes it to the bag when recording.
  template <class M>
  void record(const std::string& topic, const M& msg, bool latched = false) {
    ++published_[topic];
    if (bag_) bag_->write(topic, now(), msg, latched);
  }
  void sendTransforms(const std::vector<geometry_msgs::TransformStamped>& tfs);
  // Lockstep (SimConfig::lockstep).
  void waitForDriverReady();
  void applyDueCommands();
  void waitForDriver();
  /// Whether the driver node (driver_name_) is registered and answers on its XML-RPC port.
  bool driverAnswers() const;
  bool lockstepTick() const { return lockstep_steps_ > 0 && sim_->steps() % lockstep_steps_ == 0; }
  void onDriveCommand(const ros::MessageEvent<const ssma_msgs::DriveCommand>& event);
  void onTwist(const geometry_msgs::Twist::ConstPtr& msg);
  /// ~set_real_time_factor: the factor from now on (0: as fast as it runs); a negative or
  /// non-finite one is refused and counted.
  void onRealTimeFactor(const std_msgs::Float64::ConstPtr& msg);
  /// Service thread: hands the request to the sim's thread and waits for it to be done.
  bool onReset(ssma_msgs::ResetVehicle::Request& req, ssma_msgs::ResetVehicle::Response& res);
  /// Sim thread: performs the resets that are due now (in lockstep, those whose tick's
  /// command acts now; unstamped ones at once).
  void serviceResets();
  ros::Time now() const { return ros::Time(sim_->time()); }
  double wallSeconds() const;

  std::unique_ptr<Simulator> sim_;
  std::unique_ptr<TerrainRenderer> renderer_;
  std::string ground_truth_dir_, stats_file_;
  ros::Publisher clock_pub_, imu_pub_, state_pub_, gps_pub_, image_pub_, info_pub_, odom_pub_;
  ros::Publisher terrain_pub_, terrain_type_pub_, terrain_display_pub_, marker_pub_, diag_pub_;
  ros::Subscriber drive_sub_, twist_sub_, rtf_sub_;
  ros::ServiceServer reset_srv_;
  // Resets are requested on a thread of their own and performed by the sim's thread at the
  // instant they belong to, so that when a reset happens does not depend on when it arrived.
  struct ResetRequest {
    const ssma_msgs::ResetVehicle::Request* req;
    ssma_msgs::ResetVehicle::Response* res;
    double acts_at;  //!< s of sim time; < 0: at once
    bool done = false;
  };
  ros::CallbackQueue reset_queue_;
  std::unique_ptr<ros::AsyncSpinner> reset_spinner_;
  std::mutex reset_mutex_;
  std::condition_variable reset_done_;
  std::vector<ResetRequest*> reset_requests_;
  uint64_t late_resets_ = 0;  //!< stamped resets that arrived after their instant
  bool stopping_ = false;     //!< the run has ended: waiting resets fail
  tf2_ros::TransformBroadcaster tf_;
  tf2_ros::StaticTransformBroadcaster static_tf_;
  std::chrono::steady_clock::time_point wall_start_;
  uint64_t camera_frames_ = 0;
  uint64_t rejected_commands_ = 0;
  // Lockstep (SimConfig::lockstep): physics steps of a control period (0: off); whether a
  // driver is engaged (its ready message or a stamped command came, and its publisher is
  // still connected); the stamp of the newest valid stamped DriveCommand; the commands
  // stamped later than the sim's time, applied when it gets there.
  uint64_t lockstep_steps_ = 0;
  bool driver_engaged_ = false;
  std::string driver_name_;  //!< the node of the newest /cmd_drive message (its callerid)
  bool started_with_driver_ = false;
  double last_command_stamp_ = -1.0;
  struct PendingCommand {
    double acts_at;                    //!< s of sim time
    DriveCommand command;
    ssma_msgs::DriveCommand message;  //!< written to the bag when it acts
  };
  std::deque<PendingCommand> pending_commands_;
  uint64_t lockstep_waits_ = 0;     //!< control ticks that had to wait for their command
  uint64_t lockstep_timeouts_ = 0;  //!< waits given up after lockstep_timeout s of wall time
  uint64_t driver_losses_ = 0;      //!< times the driver's cmd_drive publisher went away
  std::map<std::string, uint64_t> published_;  //!< messages published per topic
  std::unique_ptr<BagRecorder> bag_;
  std::string bag_path_;
  uint64_t resets_ = 0;
  double render_ms_total_ = 0.0;
  double last_diag_wall_ = 0.0;
  double last_diag_sim_ = 0.0;
  double rtf_recent_ = 0.0;
  // The real-time factor in force (SimConfig::real_time_factor until ~set_real_time_factor
  // changes it) and the sim and wall times it took effect at.
  double rtf_ = 0.0, rtf_sim0_ = 0.0, rtf_wall0_ = 0.0;
  uint64_t bad_rtf_ = 0;  //!< refused ~set_real_time_factor messages
  std::vector<uint8_t> rgb_;
};

}  // namespace ssma_sim
