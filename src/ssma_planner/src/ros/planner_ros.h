// planner_node: drives the vehicle to a goal on the mobility map.
//
// In: goals from /move_base_simple/goal (rviz's "2D Nav Goal") or the move_base action
// (move_base_msgs/MoveBaseAction); the pose and speed of base_link from ~odom_topic
// (ground_truth/odom, or vo/odom), put into the map frame through TF; the costs from
// /mobility/costmap (~costs: costmap, the mobility-aware planner), from the simulator's
// /ground_truth/terrain classes (ground_truth, the oracle) or none (the mobility-unaware
// planner); the obstacle cells (100) of /ground_truth/terrain (~obstacles: ground_truth).
// Out: /cmd_drive (ssma_msgs/DriveCommand, SPEED mode; RAW while freeing a stuck vehicle) at
// ~control_rate Hz of sim time, computed on the odometry sample that is the newest state at
// each tick and stamped with the tick (as driver_node does, so that a simulator in lockstep
// waits for it); planner/global_plan, planner/path (the chosen band) and
// planner/tilt_paths/deg_NN (nav_msgs/Path); planner/max_tilt (std_msgs/Float32, deg: the
// steepest tilt at which the plan stays feasible, NaN when none); /diagnostics.
//
// The vehicle holds (speed 0) with no goal, before the obstacles arrive, with a stale
// costmap, a lost pose (NaN, no transform) or no plan; a goal that is not finite, in another
// frame without a transform, outside the map or inside an obstacle is refused with the
// reason (the action's status text and a log line); one without a plan for
// ~unreachable_timeout s, or not reached in ~goal_timeout s, or on which the stuck recovery
// gave up, is aborted.
#pragma once

#include <actionlib/server/simple_action_server.h>
#include <move_base_msgs/MoveBaseAction.h>
#include <ros/ros.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <geometry_msgs/PoseStamped.h>
#include <nav_msgs/OccupancyGrid.h>
#include <nav_msgs/Odometry.h>
#include <nav_msgs/Path.h>

#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "planner_node_config.h"
#include "ssma_planner/global_planner.h"
#include "ssma_planner/recovery.h"
#include "ssma_planner/tilt_planner.h"

namespace ssma_planner {

/// Every parameter of the node, read and validated before the node starts.
struct PlannerParams {
  PlannerNodeConfig node;
  PlannerConfig planner;
  RecoveryConfig recovery;
};
/// From the private namespace; ConfigError names the first bad key.
PlannerParams readPlannerParams(const ros::NodeHandle& pnh);

/// The control instants k * period of sim time and the odometry sample serving each: tick t is
/// served by the sample stamped s with s <= t < s + odom_period (driver_node's rule).
class ControlTicks {
 public:
  ControlTicks(double period, double odom_period) : period_(period), odom_period_(odom_period) {}
  /// The ticks a sample stamped `stamp` serves, in order; false when time went backwards.
  bool due(double stamp, std::vector<double>* ticks);
  double period() const { return period_; }
  double odomPeriod() const { return odom_period_; }

 private:
  double period_, odom_period_;
  long next_ = 1;
  double last_ = -1e300;
};

class PlannerNode {
 public:
  PlannerNode(ros::NodeHandle& nh, const PlannerParams& params);
  /// Waits (wall time, up to `timeout` s) for the simulator's connections, then sends the ready
  /// message (a hold stamped 0: a simulator in lockstep starts on it).
  void start(double timeout);

 private:
  using ActionServer = actionlib::SimpleActionServer<move_base_msgs::MoveBaseAction>;

  void onOdom(const nav_msgs::Odometry::ConstPtr& msg);
  void onTerrain(const nav_msgs::OccupancyGrid::ConstPtr& msg);
  void onCostmap(const nav_msgs::OccupancyGrid::ConstPtr& msg);
  void onSimpleGoal(const geometry_msgs::PoseStamped::ConstPtr& msg);
  void onActionGoal();
  void onActionPreempt();

  /// The goal's reason for refusal ("" when accepted, and then it is the goal).
  std::string setGoal(const geometry_msgs::PoseStamped& goal, bool from_action);
  void endGoal(bool success, const std::string& text);
  void tick(const ros::Time& t, const nav_msgs::Odometry* odom);
  void drive(const ros::Time& t, const Pose2& pose, double speed, double uphill_pitch);
  bool replan(const ros::Time& t, const Pose2& pose);
  void hold(const ros::Time& t, const std::string& why);
  void publishCommand(const ros::Time& t, uint8_t mode, double speed, double steering, double accelerator, int direction);
  void publishPath(ros::Publisher& pub, const std::vector<Pose2>& poses, const ros::Time& t);
  void publishDiagnostics(const ros::Time& t);
  static GridGeometry geometryOf(const nav_msgs::OccupancyGrid& g);

  PlannerParams params_;
  ros::NodeHandle nh_;
  tf2_ros::Buffer tf_;
  tf2_ros::TransformListener tf_listener_;
  ros::Publisher cmd_pub_, global_pub_, band_pub_, tilt_pub_, diag_pub_;
  ros::Publisher held_pub_;  //!< planner/idle_hold (std_msgs/Time, latched): the tick being held
  std::vector<ros::Publisher> pass_pubs_;
  ros::Subscriber odom_sub_, terrain_sub_, costmap_sub_, goal_sub_;
  std::unique_ptr<ActionServer> action_;
  ControlTicks ticks_;

  PlanningMap map_;
  bool map_dirty_ = false;
  bool have_obstacles_ = false;
  GlobalPlanner global_;
  TiltPlanner tilt_;
  StuckRecovery recovery_;

  struct Goal {
    double x = 0, y = 0;
    ros::Time since;  //!< the tick it starts driving (after goal_settle): its time counts from here
    bool from_action = false;
  };
  /// Answers the held ticks (zero commands) and ends the idle hold until the next goal's end.
  void releaseHold(const char* why);
  bool lockstep_ = false;
  bool hold_armed_ = true;             //!< the next idle tick is held (PlannerNodeConfig::idle_hold)
  std::vector<ros::Time> held_ticks_;  //!< ticks not answered yet, in order
  ros::WallTime held_since_;
  ros::WallTimer hold_timer_;
  ros::Time last_tick_;                //!< the latest tick served
  // PlannerNodeConfig::costmap_sync: ticks waiting for their costmap, with their odometry
  bool sync_ = false;
  std::vector<std::pair<ros::Time, nav_msgs::Odometry::ConstPtr>> sync_ticks_;
  ros::WallTime sync_since_;
  ros::Time costmap_stamp_;  //!< the newest pasted costmap's stamp
  std::deque<nav_msgs::OccupancyGrid::ConstPtr> pending_costmaps_;  //!< not yet a tick's
  /// Serves the waiting ticks whose costmap is in (all of them with `all`).
  void serveSyncTicks(bool all);
  /// The newest pending costmap stamped up to `upto` becomes the map; older ones are dropped.
  void applyPendingCostmaps(double upto);
  /// The costmap `msg` (received at `received`) becomes the map's costs.
  void applyCostmap(const nav_msgs::OccupancyGrid& msg, const ros::Time& received);
  std::optional<Goal> goal_;
  std::vector<Pose2> path_;
  size_t path_index_ = 0;
  ros::Time last_plan_, last_plan_ok_, last_costmap_;
  bool have_costmap_ = false;
  struct Backoff {
    bool active = false;
    double x = 0, y = 0;
    ros::Time since;
    double steering = 0.0;  //!< rad, of the reverse arc
    double chord = 0.0;     //!< m from the start the arc ends at
  } backoff_;
  void startBackoff(const ros::Time& t, const Pose2& pose, const char* why);
  /// A stop before ground the vehicle cannot take: marks it lethal (all of a box `length` x
  /// `width` m ahead, or its low-mobility cells), then backs off (or holds) with `reason`.
  void markAheadAndBackOff(const ros::Time& t, const Pose2& pose, double from, double length, bool only_low,
                           const std::string& reason, const char* why, double width);
  /// Loads heights_dir's heights when they are there; true once loaded (or none wanted).
  bool loadHeights();
  bool heights_loaded_ = false;
  ros::WallTime heights_tried_;
  double last_command_speed_ = 0.0;
  std::string state_ = "idle";  //!< what the last tick did
  std::string reason_;           //!< why it holds, or what limits the plan
  std::string hold_reason_;      //!< the last hold's reason (logged when it changes)
  std::string plan_failure_;     //!< why the last global plan failed
  static constexpr double kPitchTimeConstant = 0.5;  //!< s, low-pass of the pitch
  double pitch_filtered_ = std::numeric_limits<double>::quiet_NaN();
  double max_tilt_deg_ = std::numeric_limits<double>::quiet_NaN();
  double slope_ahead_deg_ = 0.0;
  ros::Time last_diagnostics_;
  std::map<std::string, long> counts_;  //!< faults and events by name (diagnostics)
  double global_ms_last_ = 0, global_ms_max_ = 0, tilt_ms_sum_ = 0, tilt_ms_max_ = 0;
  long tilt_cycles_ = 0;
};

}  // namespace ssma_planner
