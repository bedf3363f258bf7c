#include "planner_ros.h"

#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/TransformStamped.h>
#include <ros/master.h>
#include <std_msgs/Float32.h>
#include <std_msgs/Time.h>
#include <tf2/LinearMath/Matrix3x3.h>
#include <tf2/LinearMath/Quaternion.h>
#include <tf2/LinearMath/Transform.h>
#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "ssma_config/xmlrpc_yaml.h"
#include "ssma_msgs/DriveCommand.h"
#include "ssma_planner/config_loader.h"

namespace ssma_planner {

namespace {

std::string fmt(const char* f, double a) {
  char b[128];
  std::snprintf(b, sizeof b, f, a);
  return b;
}

bool finite(const geometry_msgs::Pose& p) {
  return std::isfinite(p.position.x) && std::isfinite(p.position.y) && std::isfinite(p.position.z) &&
         std::isfinite(p.orientation.x) && std::isfinite(p.orientation.y) && std::isfinite(p.orientation.z) &&
         std::isfinite(p.orientation.w);
}

double ms(std::chrono::steady_clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

}  // namespace

PlannerParams readPlannerParams(const ros::NodeHandle& pnh) {
  XmlRpc::XmlRpcValue params;
  YAML::Node root;
  if (pnh.getParam("", params)) root = ssma_config::xmlRpcToYaml(params);
  PlannerParams p;
  p.node = loadPlannerNodeConfig(root);
  std::set<std::string> node_keys = plannerNodeKeys();
  loadPlannerConfig(root, &p.planner, &p.recovery, node_keys);
  p.planner.cost.use_mobility = p.node.costs != CostSource::kNone;
  return p;
}

bool ControlTicks::due(double stamp, std::vector<double>* ticks) {
  constexpr double eps = 1e-9;
  ticks->clear();
  if (stamp < last_ - eps) return false;
  last_ = stamp;
  long k = std::max(next_, static_cast<long>(std::ceil(stamp / period_ - eps)));
  while (k * period_ < stamp + odom_period_ - eps) ticks->push_back(k++ * period_);
  next_ = std::max(next_, k);
  return true;
}

GridGeometry PlannerNode::geometryOf(const nav_msgs::OccupancyGrid& g) {
  GridGeometry w;
  w.resolution = g.info.resolution;
  w.origin_x = g.info.origin.position.x;
  w.origin_y = g.info.origin.position.y;
  w.width = static_cast<int>(g.info.width);
  w.height = static_cast<int>(g.info.height);
  return w;
}

PlannerNode::PlannerNode(ros::NodeHandle& nh, const PlannerParams& params)
    : params_(params),
      nh_(nh),
      tf_listener_(tf_),
      ticks_(1.0 / params.node.control_rate, 0.02),
      map_(params.node.geometry(), params.planner.cost, params.planner.vehicle, params.planner.tilt,
           params.planner.global.slope_obstacles),
      global_(params.planner.global, params.planner.vehicle),
      tilt_(params.planner),
      recovery_(params.recovery) {
  const PlannerNodeConfig& c = params_.node;
  double lockstep = 0.0, odom_rate = 50.0;
  nh.param("/sim/lockstep", lockstep, 0.0);
  nh.param("/sim/sensors/odom_rate", odom_rate, 50.0);
  double period = 1.0 / c.control_rate;
  lockstep_ = lockstep > 0;
  if (lockstep > 0) {
    if (std::abs(lockstep - period) > 1e-9)
      ROS_INFO("planner: the simulator's lockstep sets the control period: %.3f s", lockstep);
    period = lockstep;
  }
  ticks_ = ControlTicks(period, 1.0 / std::max(1.0, odom_rate));

  cmd_pub_ = nh.advertise<ssma_msgs::DriveCommand>("cmd_drive", 100);
  global_pub_ = nh.advertise<nav_msgs::Path>("planner/global_plan", 1, true);
  band_pub_ = nh.advertise<nav_msgs::Path>("planner/path", 1);
  tilt_pub_ = nh.advertise<std_msgs::Float32>("planner/max_tilt", 10);
  held_pub_ = nh.advertise<std_msgs::Time>("planner/idle_hold", 1, true);
  diag_pub_ = nh.advertise<diagnostic_msgs::DiagnosticArray>("diagnostics", 10);
  if (c.publish_passes)
    for (int k = 0; k < params_.planner.tilt.passes; ++k) {
      char name[64];
      std::snprintf(name, sizeof name, "planner/tilt_paths/deg_%02d", static_cast<int>(std::lround(tilt_.tiltDeg(k))));
      pass_pubs_.push_back(nh.advertise<nav_msgs::Path>(name, 1));
    }
  odom_sub_ = nh.subscribe(c.odom_topic, 1000, &PlannerNode::onOdom, this, ros::TransportHints().tcpNoDelay());
  terrain_sub_ = nh.subscribe("ground_truth/terrain", 1, &PlannerNode::onTerrain, this);
  if (c.costs == CostSource::kCostmap)  // costmap_sync: every costmap is some tick's, none may be lost
    costmap_sub_ = nh.subscribe("mobility/costmap", c.costmap_sync > 0 ? 50 : 2, &PlannerNode::onCostmap, this);
  goal_sub_ = nh.subscribe("move_base_simple/goal", 10, &PlannerNode::onSimpleGoal, this);
  action_ = std::make_unique<ActionServer>(nh, "move_base", false);
  action_->registerGoalCallback([this] { onActionGoal(); });
  action_->registerPreemptCallback([this] { onActionPreempt(); });
  action_->start();
  sync_ = lockstep_ && c.costs == CostSource::kCostmap && c.costmap_sync > 0;
  if ((c.idle_hold > 0 && lockstep_) || sync_)
    hold_timer_ = nh.createWallTimer(ros::WallDuration(0.05), [this](const ros::WallTimerEvent&) {
      if (!held_ticks_.empty() && (ros::WallTime::now() - held_since_).toSec() > params_.node.idle_hold)
        releaseHold("no goal within idle_hold");
      if (!sync_ticks_.empty() && (ros::WallTime::now() - sync_since_).toSec() > params_.node.costmap_sync_timeout) {
        ++counts_["costmap_sync_timeouts"];
        ROS_WARN("planner: no costmap stamped %.2f s or later within costmap_sync_timeout: serving %zu tick(s) "
                 "without it (this run will not repeat exactly)",
                 sync_ticks_.front().first.toSec() - params_.node.costmap_sync, sync_ticks_.size());
        serveSyncTicks(true);
      }
    });
  ROS_INFO("planner: costs %s, obstacles %s, %dx%d cells of %.2f m, %d tilt passes, control every %.3f s",
           toString(c.costs).c_str(), c.obstacles.c_str(), map_.geometry().width, map_.geometry().height,
           map_.geometry().resolution, params_.planner.tilt.passes, ticks_.period());
}

void PlannerNode::start(double timeout) {
  // costmap_sync: the sim starts once the camera and proprioceptive nodes are up (their
  // publishers stand for them: each subscribes as it advertises; map_node waits for the clock).
  // What they lose before then is stamped before the first goal's reset, which clears the map.
  const std::vector<std::string> chain_topics = {nh_.resolveName("mobility/proprio"),
                                                 nh_.resolveName("mobility/visual_probs")};
  auto chain_up = [&] {
    ros::master::V_TopicInfo topics;
    if (!ros::master::getTopics(topics)) return false;
    size_t found = 0;
    for (const auto& name : chain_topics)
      for (const auto& t : topics) found += t.name == name ? 1 : 0;
    return found == chain_topics.size();  // map_node itself waits for the clock to start
  };
  bool chain = !sync_;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout);
  while (ros::ok() && std::chrono::steady_clock::now() < deadline) {
    chain = chain || chain_up();
    if (cmd_pub_.getNumSubscribers() > 0 && odom_sub_.getNumPublishers() > 0 && chain) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  if (!chain) ROS_WARN("planner: the perception chain (mobility/proprio, mobility/visual_probs) "
                       "is not up after %.0f s: starting without it (this run will not repeat exactly)", timeout);
  publishCommand(ros::Time(), ssma_msgs::DriveCommand::SPEED, 0.0, 0.0, 0.0, 0);
}

void PlannerNode::onTerrain(const nav_msgs::OccupancyGrid::ConstPtr& msg) {
  const GridGeometry w = geometryOf(*msg);
  if (w.size() == 0 || msg->data.size() != w.size() || std::abs(msg->info.origin.orientation.z) > 1e-6) {
    ++counts_["dropped_bad_terrain_grid"];
    ROS_ERROR("planner: ground_truth/terrain: %zu cells for %dx%d (or rotated): ignored", msg->data.size(), w.width, w.height);
    return;
  }
  std::vector<uint8_t> obstacles(w.size());
  for (size_t i = 0; i < w.size(); ++i) obstacles[i] = msg->data[i] == 100 ? 1 : 0;
  try {
    map_.pasteObstacles(w, obstacles);
    if (params_.node.costs == CostSource::kGroundTruth) {
      const auto& cc = params_.planner.cost.class_cost;
      std::vector<int8_t> costs(w.size(), -1);
      for (size_t i = 0; i < w.size(); ++i) {
        const int8_t v = msg->data[i];
        if (v >= 0 && v <= 2) costs[i] = static_cast<int8_t>(std::lround(cc[v]));
      }
      map_.pasteCosts(w, costs);
    }
  } catch (const std::invalid_argument& e) {
    ++counts_["dropped_bad_terrain_grid"];
    ROS_ERROR("planner: ground_truth/terrain: %s: ignored", e.what());
    return;
  }
  map_dirty_ = true;
  have_obstacles_ = true;
  ROS_INFO("planner: %s from ground_truth/terrain", params_.node.costs == CostSource::kGroundTruth
                                                         ? "obstacles and the ground-truth classes"
                                                         : "obstacle cells");
}

void PlannerNode::onCostmap(const nav_msgs::OccupancyGrid::ConstPtr& msg) {
  if (!msg->header.frame_id.empty() && msg->header.frame_id != params_.node.map_frame) {
    ++counts_["dropped_costmap_frame"];
    ROS_WARN_THROTTLE(10, "planner: mobility/costmap in frame '%s', not '%s': dropped", msg->header.frame_id.c_str(),
                      params_.node.map_frame.c_str());
    return;
  }
  if (msg->data.size() != geometryOf(*msg).size()) {
    ++counts_["dropped_bad_costmap"];
    return;
  }
  if (!sync_) return applyCostmap(*msg, ros::Time::now());
  // costmap_sync: it waits for the tick it belongs to (serveSyncTicks).
  pending_costmaps_.push_back(msg);
  costmap_stamp_ = std::max(costmap_stamp_, msg->header.stamp);
  serveSyncTicks(false);
}

void PlannerNode::applyCostmap(const nav_msgs::OccupancyGrid& msg, const ros::Time& received) {
  try {
    // map_node's costmap is its whole explored area: what is outside it is unknown (an empty
    // one: the map was cleared, e.g. at a new goal of ssma navigate).
    map_.replaceCosts(geometryOf(msg), msg.data);
  } catch (const std::invalid_argument& e) {
    ++counts_["dropped_bad_costmap"];
    ROS_WARN_THROTTLE(10, "planner: mobility/costmap: %s: dropped", e.what());
    return;
  }
  map_dirty_ = true;
  have_costmap_ = true;
  last_costmap_ = received;
}

void PlannerNode::applyPendingCostmaps(double upto) {
  // Each costmap holds the whole map: the newest stamped up to `upto` is the map of the tick
  // (of equal stamps the later: a clear's empty one), whatever else has come since.
  nav_msgs::OccupancyGrid::ConstPtr newest;
  std::deque<nav_msgs::OccupancyGrid::ConstPtr> later;
  for (const auto& m : pending_costmaps_) {
    if (m->header.stamp.toSec() > upto) later.push_back(m);
    else if (!newest || m->header.stamp >= newest->header.stamp) newest = m;
  }
  pending_costmaps_.swap(later);
  if (newest) applyCostmap(*newest, newest->header.stamp);
}

void PlannerNode::serveSyncTicks(bool all) {
  const double lag = params_.node.costmap_sync;  // seconds: a tick minus it may be before 0
  size_t n = 0;
  // Until the first costmap, and before idle_hold_from, the ticks go: the chain's first window is
  // not full yet and its nodes are warming up; the vehicle waits idle for its first goal, whose
  // reset clears the map.
  auto open = [&](const ros::Time& t) {
    return costmap_stamp_.isZero() || (params_.node.idle_hold > 0 && t.toSec() < params_.node.idle_hold_from - 1e-6);
  };
  while (n < sync_ticks_.size() &&
         (all || open(sync_ticks_[n].first) || sync_ticks_[n].first.toSec() - lag <= costmap_stamp_.toSec())) {
    applyPendingCostmaps(sync_ticks_[n].first.toSec() - lag);
    tick(sync_ticks_[n].first, sync_ticks_[n].second.get());
    ++n;
  }
  sync_ticks_.erase(sync_ticks_.begin(), sync_ticks_.begin() + static_cast<long>(n));
  if (!sync_ticks_.empty() && n > 0) sync_since_ = ros::WallTime::now();
}

std::string PlannerNode::setGoal(const geometry_msgs::PoseStamped& in, bool from_action) {
  if (!finite(in.pose)) return "the goal is not a finite pose";
  geometry_msgs::PoseStamped g = in;
  const std::string frame = in.header.frame_id.empty() ? params_.node.map_frame : in.header.frame_id;
  if (frame != params_.node.map_frame) {
    try {
      const geometry_msgs::TransformStamped t = tf_.lookupTransform(params_.node.map_frame, frame, ros::Time(0));
      tf2::Transform tr;
      tr.setOrigin({t.transform.translation.x, t.transform.translation.y, t.transform.translation.z});
      tr.setRotation({t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w});
      const tf2::Vector3 p = tr * tf2::Vector3(in.pose.position.x, in.pose.position.y, in.pose.position.z);
      g.pose.position.x = p.x();
      g.pose.position.y = p.y();
    } catch (const tf2::TransformException& e) {
      return "no transform from the goal's frame '" + frame + "' to '" + params_.node.map_frame + "': " + e.what();
    }
  }
  // Steep or soft ground marked on the way to the last goal: learnt afresh, or kept but near
  // this goal (keep_marks). Before the goal's check: an old mark does not refuse it.
  if (params_.node.keep_marks)
    map_.clearMarksNear(g.pose.position.x, g.pose.position.y, params_.node.keep_marks_clear);
  else
    map_.clearMarks();
  map_.rebuild();
  map_dirty_ = false;
  const std::string why = global_.checkGoal(map_, g.pose.position.x, g.pose.position.y);
  if (!why.empty()) return why;
  if (goal_ && goal_->from_action && action_->isActive() && !from_action) {
    move_base_msgs::MoveBaseResult r;
    action_->setPreempted(r, "a new goal on move_base_simple/goal");
  }
  // It starts goal_settle after the held tick (the same tick every run), or after the next one.
  const ros::Time from = held_ticks_.empty() ? last_tick_ + ros::Duration(ticks_.period()) : held_ticks_.front();
  const ros::Time start = from + ros::Duration(params_.node.goal_settle);
  goal_ = Goal{g.pose.position.x, g.pose.position.y, start, from_action};
  path_.clear();
  path_index_ = 0;
  last_plan_ = ros::Time();
  last_plan_ok_ = start;
  recovery_.reset();
  tilt_.reset();
  backoff_.active = false;
  pitch_filtered_ = std::numeric_limits<double>::quiet_NaN();
  ++counts_["goals_accepted"];
  ROS_INFO("planner: goal (%.2f, %.2f) accepted, driving from %.2f s", goal_->x, goal_->y, start.toSec());
  if (!held_ticks_.empty()) releaseHold("a goal");
  return "";
}

void PlannerNode::onSimpleGoal(const geometry_msgs::PoseStamped::ConstPtr& msg) {
  const std::string why = setGoal(*msg, false);
  if (!why.empty()) {
    ++counts_["goals_refused"];
    ROS_WARN("planner: goal refused: %s", why.c_str());
  }
}

void PlannerNode::onActionGoal() {
  const auto goal = action_->acceptNewGoal();
  const std::string why = setGoal(goal->target_pose, true);
  if (!why.empty()) {
    ++counts_["goals_refused"];
    ROS_WARN("planner: goal refused: %s", why.c_str());
    action_->setAborted(move_base_msgs::MoveBaseResult(), "refused: " + why);
  }
}

void PlannerNode::releaseHold(const char* why) {
  if (held_ticks_.empty()) return;
  ROS_INFO("planner: idle hold of %zu tick(s) from %.2f s released: %s", held_ticks_.size(),
           held_ticks_.front().toSec(), why);
  for (const ros::Time& t : held_ticks_) publishCommand(t, ssma_msgs::DriveCommand::SPEED, 0.0, 0.0, 0.0, 0);
  held_ticks_.clear();
  hold_armed_ = false;
}

void PlannerNode::onActionPreempt() {
  if (goal_ && goal_->from_action) {
    goal_.reset();
    hold_armed_ = true;
  }
  action_->setPreempted(move_base_msgs::MoveBaseResult(), "preempted");
}

void PlannerNode::endGoal(bool success, const std::string& in) {
  if (!goal_) return;
  // The tick it ended at, for whoever measures the goal's time and path (ssma navigate).
  const std::string text = in + fmt(" (ended at %.2f s)", last_tick_.toSec());
  hold_armed_ = true;
  ++counts_[success ? "goals_reached" : "goals_aborted"];
  if (success) ROS_INFO("planner: %s", text.c_str());
  else ROS_WARN("planner: %s", text.c_str());
  if (goal_->from_action && action_->isActive()) {
    move_base_msgs::MoveBaseResult r;
    if (success) action_->setSucceeded(r, text);
    else action_->setAborted(r, text);
  }
  goal_.reset();
  path_.clear();
  tilt_.reset();
}

void PlannerNode::onOdom(const nav_msgs::Odometry::ConstPtr& msg) {
  std::vector<double> due;
  if (!ticks_.due(msg->header.stamp.toSec(), &due)) {
    ++counts_["time_jumped_back"];
    ROS_WARN("planner: sim time jumped back: ticks start over");
    ticks_ = ControlTicks(ticks_.period(), ticks_.odomPeriod());
    ticks_.due(msg->header.stamp.toSec(), &due);
  }
  const bool ok = finite(msg->pose.pose) && std::isfinite(msg->twist.twist.linear.x);
  if (!ok) ++counts_["dropped_nan_odometry"];
  for (double t : due) {
    if (sync_) {  // served once its costmap is in (serveSyncTicks)
      if (sync_ticks_.empty()) sync_since_ = ros::WallTime::now();
      sync_ticks_.emplace_back(ros::Time(t), ok ? msg : nav_msgs::Odometry::ConstPtr());
      continue;
    }
    tick(ros::Time(t), ok ? msg.get() : nullptr);
  }
  if (sync_) serveSyncTicks(false);
}

void PlannerNode::hold(const ros::Time& t, const std::string& why) {
  publishCommand(t, ssma_msgs::DriveCommand::SPEED, 0.0, 0.0, 0.0, 0);
  last_command_speed_ = 0.0;
  if (why != hold_reason_) ROS_INFO("planner: holding: %s", why.c_str());
  hold_reason_ = why;
  state_ = "hold";
  reason_ = why;
}

void PlannerNode::tick(const ros::Time& t, const nav_msgs::Odometry* odom) {
  last_tick_ = t;
  if (t - last_diagnostics_ >= ros::Duration(1.0)) {
    publishDiagnostics(t);
    last_diagnostics_ = t;
  }
  if (!goal_ && lockstep_ && params_.node.idle_hold > 0 && (hold_armed_ || !held_ticks_.empty()) &&
      t.toSec() >= params_.node.idle_hold_from - 1e-6) {
    if (held_ticks_.empty()) {
      held_since_ = ros::WallTime::now();
      std_msgs::Time m;  // for whoever resets the vehicle for the next goal (ssma navigate)
      m.data = t;
      held_pub_.publish(m);
    }
    held_ticks_.push_back(t);  // answered when a goal arrives (releaseHold)
    state_ = "idle (holding the sim for a goal)";
    return;
  }
  if (!odom) return hold(t, "pose lost: odometry not finite");
  // base_link in the map frame.
  geometry_msgs::Pose p = odom->pose.pose;
  const std::string frame = odom->header.frame_id.empty() ? params_.node.map_frame : odom->header.frame_id;
  tf2::Transform pose;
  pose.setOrigin({p.position.x, p.position.y, p.position.z});
  pose.setRotation({p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w});
  if (frame != params_.node.map_frame) {
    try {
      const geometry_msgs::TransformStamped m = tf_.lookupTransform(params_.node.map_frame, frame, ros::Time(0));
      tf2::Transform tr;
      tr.setOrigin({m.transform.translation.x, m.transform.translation.y, m.transform.translation.z});
      tr.setRotation({m.transform.rotation.x, m.transform.rotation.y, m.transform.rotation.z, m.transform.rotation.w});
      pose = tr * pose;
    } catch (const tf2::TransformException& e) {
      ++counts_["pose_lost"];
      return hold(t, "pose lost: no transform " + params_.node.map_frame + " <- " + frame);
    }
  }
  double roll, pitch, yaw;
  tf2::Matrix3x3(pose.getRotation()).getRPY(roll, pitch, yaw);
  const Pose2 pose2{pose.getOrigin().x(), pose.getOrigin().y(), yaw};
  // REP 103: pitch about y (left) is positive nose down; uphill is nose up. Low-passed (0.5 s):
  // a bump's pitch is not a slope.
  const double alpha = std::min(1.0, ticks_.period() / kPitchTimeConstant);
  pitch_filtered_ = std::isfinite(pitch_filtered_) ? pitch_filtered_ + alpha * (-pitch - pitch_filtered_) : -pitch;
  drive(t, pose2, odom->twist.twist.linear.x, pitch_filtered_);
}

void PlannerNode::drive(const ros::Time& t, const Pose2& pose, double speed, double uphill_pitch) {
  const PlannerNodeConfig& c = params_.node;
  if (!goal_) {
    publishCommand(t, ssma_msgs::DriveCommand::SPEED, 0.0, 0.0, 0.0, 0);
    state_ = "idle";
    reason_.clear();
    return;
  }
  if (t < goal_->since - ros::Duration(1e-6)) return hold(t, "settling before the goal");
  if (!have_obstacles_) return hold(t, "waiting for the obstacle cells (ground_truth/terrain)");
  if (!loadHeights()) return hold(t, "waiting for the ground heights of " + params_.node.heights_dir);
  if (c.costs == CostSource::kCostmap) {
    if (!have_costmap_) return hold(t, "waiting for the first mobility/costmap");
    // costmap_sync: its stamp against the tick (the same every run); else its arrival, against ROS time.
    const double age = ((sync_ ? t : ros::Time::now()) - last_costmap_).toSec();
    if (age > c.costmap_timeout) {
      ++counts_["stale_costmap_ticks"];
      return hold(t, fmt("costmap stale: the last one is %.1f s old", age));
    }
  }
  if (action_->isActive() && goal_->from_action) {
    move_base_msgs::MoveBaseFeedback f;
    f.base_position.header.stamp = t;
    f.base_position.header.frame_id = c.map_frame;
    f.base_position.pose.position.x = pose.x;
    f.base_position.pose.position.y = pose.y;
    f.base_position.pose.orientation.z = std::sin(pose.yaw / 2);
    f.base_position.pose.orientation.w = std::cos(pose.yaw / 2);
    action_->publishFeedback(f);
  }
  const double to_goal = std::hypot(goal_->x - pose.x, goal_->y - pose.y);
  if (to_goal <= c.goal_tolerance) {
    endGoal(true, fmt("goal reached in %.1f s", (t - goal_->since).toSec()));
    return hold(t, "goal reached");
  }
  if ((t - goal_->since).toSec() > c.goal_timeout) {
    endGoal(false, fmt("aborted: the goal was not reached in %.0f s (goal_timeout)", c.goal_timeout));
    return hold(t, "goal timed out");
  }
  // A stuck vehicle frees itself (driver.yaml's recovery) before anything is planned.
  RawCommand raw;
  const StuckRecovery::State rs = recovery_.update(t.toSec(), last_command_speed_, speed, &raw);
  if (rs == StuckRecovery::State::kGaveUp) {
    endGoal(false, fmt("aborted: stuck, the recovery gave up after %.0f s", params_.recovery.recovery_timeout));
    recovery_.reset();
    return hold(t, "stuck: gave up");
  }
  if (rs == StuckRecovery::State::kRecovering) {
    publishCommand(t, ssma_msgs::DriveCommand::RAW, 0.0, 0.0, raw.accelerator, raw.direction);
    state_ = "recover";
    reason_ = "stuck: rocking free";
    tilt_.reset();
    return;
  }
  if (map_dirty_) {
    map_.rebuild();
    map_dirty_ = false;
  }
  if (backoff_.active) {
    const double moved = std::hypot(pose.x - backoff_.x, pose.y - backoff_.y);
    if (moved < backoff_.chord &&
        (t - backoff_.since).toSec() < 4.0 * c.backoff_distance / c.backoff_speed) {
      publishCommand(t, ssma_msgs::DriveCommand::SPEED, -c.backoff_speed, backoff_.steering, 0.0, -1);
      last_command_speed_ = -c.backoff_speed;
      state_ = "backoff";
      return;
    }
    backoff_.active = false;
    last_plan_ = ros::Time();  // replan now
  }
  // Replan every replan_period, and at once when the path ahead is blocked.
  // Without a path, a failed plan is retried every half replan period, not every tick.
  const double since = last_plan_.isZero() ? 1e9 : (t - last_plan_).toSec();
  bool need = since >= c.replan_period || (path_.empty() && since >= 0.5 * c.replan_period);
  if (!path_.empty()) {
    path_index_ = nearestOnPath(path_, pose.x, pose.y, path_index_ > 20 ? path_index_ - 20 : 0);
    if (global_.firstBlocked(map_, path_, path_index_, c.blocked_lookahead) != GlobalPlanner::npos) {
      ++counts_["path_blocked"];
      need = true;
      path_.clear();
    } else if (std::hypot(path_[path_index_].x - pose.x, path_[path_index_].y - pose.y) > c.max_path_deviation) {
      // Off the path (a recovery, a back-off, a band that could not follow it): a path from
      // here, or the band would orbit a point inside its turning circle.
      ++counts_["path_deviations"];
      need = true;
      path_.clear();
    }
  }
  if (need && !replan(t, pose) && path_.empty() && c.backoff_distance > 0 &&
      plan_failure_.find("every way") != std::string::npos) {
    hold(t, "no forward path from here");
    startBackoff(t, pose, "no forward path from here");
    return;
  }
  if (path_.empty()) {
    if ((t - last_plan_ok_).toSec() > c.unreachable_timeout) {
      endGoal(false, "aborted: unreachable for " + fmt("%.0f s", c.unreachable_timeout) + ": " + plan_failure_);
      return hold(t, "goal unreachable");
    }
    return hold(t, "no plan: " + plan_failure_);
  }
  // The tilt passes.
  double remaining = 0.0;
  for (size_t i = path_index_ + 1; i < path_.size() && remaining <= params_.planner.teb.horizon; ++i)
    remaining += std::hypot(path_[i].x - path_[i - 1].x, path_[i].y - path_[i - 1].y);
  const auto t0 = std::chrono::steady_clock::now();
  const TiltPlan tp = tilt_.plan(map_, path_, pose, speed, uphill_pitch, remaining <= params_.planner.teb.horizon);
  const double tms = ms(std::chrono::steady_clock::now() - t0);
  tilt_ms_sum_ += tms;
  tilt_ms_max_ = std::max(tilt_ms_max_, tms);
  ++tilt_cycles_;
  max_tilt_deg_ = tp.max_feasible_tilt_deg;
  slope_ahead_deg_ = tp.slope_ahead_deg;
  std_msgs::Float32 mt;
  mt.data = static_cast<float>(tp.max_feasible_tilt_deg);
  tilt_pub_.publish(mt);
  if (band_pub_.getNumSubscribers() > 0 && tp.chosen >= 0) publishPath(band_pub_, tp.passes[tp.chosen].band.band.poses, t);
  for (size_t k = 0; k < pass_pubs_.size() && k < tp.passes.size(); ++k)
    if (pass_pubs_[k].getNumSubscribers() > 0) publishPath(pass_pubs_[k], tp.passes[k].band.band.poses, t);
  if (tp.stop && tp.low_ahead) {
    // Ground ahead that does not hold the vehicle (low mobility): its cells in a box ahead,
    // low_stop_horizon m long and 4 m wide past the footprint, are lethal until the next goal;
    // back off and plan round them.
    ++counts_["stops_low_ground"];
    return markAheadAndBackOff(t, pose, 0.5 * params_.planner.vehicle.length, params_.planner.teb.low_stop_horizon,
                               true, tp.reason, "low ground ahead", 4.0);
  }
  if (tp.stop) {
    ++counts_[tp.passes[tp.chosen].band.collides ? "stops_collision" : "stops_slope"];
    if (!tp.passes[tp.chosen].band.collides)  // the slope ahead is beyond the vehicle: a box of it
      return markAheadAndBackOff(t, pose, 0.5 * params_.planner.vehicle.length + params_.planner.global.clearance,
                                 params_.node.slope_mark_length, false, tp.reason, "a slope beyond the vehicle ahead",
                                 params_.node.slope_mark_width);
    tilt_.reset();
    return hold(t, tp.reason);
  }
  publishCommand(t, ssma_msgs::DriveCommand::SPEED, tp.speed, tp.steering, 0.0, 1);
  last_command_speed_ = tp.speed;
  state_ = "drive";
  reason_ = tp.reason;
}

bool PlannerNode::loadHeights() {
  const std::string& dir = params_.node.heights_dir;
  if (dir.empty() || heights_loaded_) return true;
  const ros::WallTime now = ros::WallTime::now();
  if ((now - heights_tried_).toSec() < 1.0) return false;
  heights_tried_ = now;
  const std::string meta_path = dir + "/terrain.yaml";
  if (!std::filesystem::exists(meta_path)) return false;
  try {
    const YAML::Node meta = YAML::LoadFile(meta_path);
    const cv::Mat image = cv::imread(dir + "/" + meta["height_image"].as<std::string>(), cv::IMREAD_UNCHANGED);
    GridGeometry w;
    w.resolution = meta["resolution"].as<double>();
    w.width = meta["width"].as<int>();
    w.height = meta["height"].as<int>();
    w.origin_x = meta["origin_x"].as<double>() - 0.5 * w.resolution;  // terrain.yaml: cell centres
    w.origin_y = meta["origin_y"].as<double>() - 0.5 * w.resolution;
    if (image.empty() || image.type() != CV_16UC1 || image.cols != w.width || image.rows != w.height)
      throw std::runtime_error("height image missing or not " + std::to_string(w.width) + "x" +
                               std::to_string(w.height) + " 16-bit");
    const double scale = meta["height_scale"].as<double>(), offset = meta["height_offset"].as<double>();
    std::vector<float> h(w.size());
    for (int r = 0; r < w.height; ++r)  // image row 0 is the largest y
      for (int c = 0; c < w.width; ++c)
        h[static_cast<size_t>(r) * w.width + c] =
            static_cast<float>(image.at<uint16_t>(w.height - 1 - r, c) * scale + offset);
    map_.pasteHeights(w, h);
    map_dirty_ = true;
    heights_loaded_ = true;
    ROS_INFO("planner: ground heights from %s", dir.c_str());
  } catch (const std::exception& e) {
    ++counts_["bad_heights"];
    ROS_ERROR_THROTTLE(10, "planner: heights_dir %s: %s", dir.c_str(), e.what());
  }
  return heights_loaded_;
}

void PlannerNode::markAheadAndBackOff(const ros::Time& t, const Pose2& pose, double from, double length, bool only_low,
                                      const std::string& reason, const char* why, double width) {
  // The ground from `from` to `from + length` m ahead of base_link, `width` m wide (only its
  // low-mobility cells with only_low), is lethal until the next goal (keep_marks: until a goal
  // within keep_marks_clear of it); back off and plan round it.
  const double c0 = std::cos(pose.yaw), s0 = std::sin(pose.yaw);
  const double r = map_.geometry().resolution;
  for (double a = from; a <= from + length; a += 0.5 * r)
    for (double l = -0.5 * width; l <= 0.5 * width; l += 0.5 * r) {
      const double x = pose.x + a * c0 - l * s0, y = pose.y + a * s0 + l * c0;
      if (!only_low || map_.classAt(x, y) == kLow) map_.markSteep(x, y);
    }
  map_.rebuild();
  path_.clear();
  last_plan_ = ros::Time();
  if (params_.node.backoff_distance > 0) {
    hold(t, reason);
    startBackoff(t, pose, why);
    return;
  }
  tilt_.reset();
  hold(t, reason);
}

void PlannerNode::startBackoff(const ros::Time& t, const Pose2& pose, const char* why) {
  const double d = params_.node.backoff_distance;
  const double k = params_.node.backoff_turns && goal_ ? global_.backoffCurvature(map_, pose, d, goal_->x, goal_->y) : 0.0;
  const double chord = std::abs(k) > 1e-9 ? std::abs(2.0 * std::sin(0.5 * k * d) / k) : d;
  backoff_ = {true, pose.x, pose.y, t, std::atan(params_.planner.vehicle.wheelbase * k), chord - 1e-3};
  ++counts_["backoffs"];
  if (k != 0.0) ++counts_["backoffs_turning"];
  ROS_INFO("planner: backing off %.1f m%s: %s", d, k > 0 ? " steering left" : (k < 0 ? " steering right" : ""), why);
  tilt_.reset();
}

bool PlannerNode::replan(const ros::Time& t, const Pose2& pose) {
  const auto t0 = std::chrono::steady_clock::now();
  GlobalPlan plan = global_.plan(map_, pose, goal_->x, goal_->y);
  global_ms_last_ = ms(std::chrono::steady_clock::now() - t0);
  global_ms_max_ = std::max(global_ms_max_, global_ms_last_);
  last_plan_ = t;
  ++counts_["replans"];
  if (!plan.ok) {
    ++counts_["plan_failures"];
    plan_failure_ = plan.reason;
    return false;
  }
  last_plan_ok_ = t;
  // Keep the current path unless the new one is clearly cheaper on today's map.
  if (!path_.empty()) {
    const double current = global_.pathCost(map_, path_, path_index_);
    if (std::isfinite(current) && plan.cost >= params_.planner.global.replace_ratio * current) return true;
  }
  path_ = std::move(plan.poses);
  path_index_ = 0;
  tilt_.reset();
  ++counts_["paths_replaced"];
  publishPath(global_pub_, path_, t);
  return true;
}

void PlannerNode::publishCommand(const ros::Time& t, uint8_t mode, double speed, double steering, double accelerator,
                                 int direction) {
  ssma_msgs::DriveCommand m;
  m.header.stamp = t;
  m.header.frame_id = "base_link";
  m.mode = mode;
  m.speed = static_cast<float>(speed);
  m.steering_angle = static_cast<float>(steering);
  m.accelerator = static_cast<float>(accelerator);
  m.direction = static_cast<int8_t>(direction);
  cmd_pub_.publish(m);
}

void PlannerNode::publishPath(ros::Publisher& pub, const std::vector<Pose2>& poses, const ros::Time& t) {
  nav_msgs::Path path;
  path.header.stamp = t;
  path.header.frame_id = params_.node.map_frame;
  path.poses.reserve(poses.size());
  for (const Pose2& q : poses) {
    geometry_msgs::PoseStamped s;
    s.header = path.header;
    s.pose.position.x = q.x;
    s.pose.position.y = q.y;
    s.pose.orientation.z = std::sin(q.yaw / 2);
    s.pose.orientation.w = std::cos(q.yaw / 2);
    path.poses.push_back(s);
  }
  pub.publish(path);
}

void PlannerNode::publishDiagnostics(const ros::Time& t) {
  diagnostic_msgs::DiagnosticArray a;
  a.header.stamp = t;
  diagnostic_msgs::DiagnosticStatus s;
  s.name = "planner";
  s.hardware_id = "ssma_planner";
  s.level = state_ == "hold" && goal_ ? diagnostic_msgs::DiagnosticStatus::WARN : diagnostic_msgs::DiagnosticStatus::OK;
  s.message = state_ + (reason_.empty() ? "" : ": " + reason_);
  auto kv = [&](const std::string& k, const std::string& v) {
    diagnostic_msgs::KeyValue x;
    x.key = k;
    x.value = v;
    s.values.push_back(x);
  };
  kv("state", state_);
  kv("costs", toString(params_.node.costs));
  kv("obstacles", params_.node.obstacles);
  kv("goal", goal_ ? fmt("%.2f", goal_->x) + " " + fmt("%.2f", goal_->y) : "none");
  kv("max_tilt_deg", fmt("%.0f", max_tilt_deg_));
  kv("slope_ahead_deg", fmt("%.1f", slope_ahead_deg_));
  kv("obstacle_cells", std::to_string(map_.obstacleCells()));
  kv("steep_cells", std::to_string(map_.steepCells()));
  kv("marked_steep_cells", std::to_string(map_.markedCells()));
  kv("global_ms_last", fmt("%.1f", global_ms_last_));
  kv("global_ms_max", fmt("%.1f", global_ms_max_));
  kv("tilt_ms_mean", fmt("%.1f", tilt_cycles_ ? tilt_ms_sum_ / tilt_cycles_ : 0.0));
  kv("tilt_ms_max", fmt("%.1f", tilt_ms_max_));
  kv("stuck_events", std::to_string(recovery_.stuckEvents()));
  kv("recoveries", std::to_string(recovery_.recoveries()));
  for (const char* k : {"goals_accepted", "goals_refused", "goals_reached", "goals_aborted", "replans", "plan_failures",
                        "paths_replaced", "path_blocked", "path_deviations", "backoffs", "backoffs_turning", "stops_slope", "stops_low_ground", "stops_collision", "stale_costmap_ticks",
                        "pose_lost", "dropped_nan_odometry", "dropped_bad_costmap", "dropped_costmap_frame",
                        "dropped_bad_terrain_grid", "time_jumped_back"})
    kv(k, std::to_string(counts_[k]));
  a.status.push_back(s);
  diag_pub_.publish(a);
}

}  // namespace ssma_planner
