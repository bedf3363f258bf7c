// SimNode (sim_ros.h), part 2 of 3: drive commands, vehicle resets and the strict lockstep
// handshake with the driver (the clock waits for its ready message and, at each control
// tick, for the command that acts then).
#include "sim_ros.h"

#include <ros/callback_queue.h>
#include <ros/master.h>
#include <ros/network.h>
#include <xmlrpcpp/XmlRpcClient.h>

#include <algorithm>
#include <cmath>

namespace ssma_sim {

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
  // Half a physics step of slack: a stamp that went through a float (rospy.Time.from_sec
  // truncates to the nanosecond below) is a hair before its step.
  const double slack = 0.5 / sim_->config().sim.physics_rate;
  bool any = false;
  for (ResetRequest* r : reset_requests_) {
    if (r->acts_at > now_s + slack) continue;  // its tick's command acts later
    if (r->acts_at >= 0.0 && r->acts_at < now_s - slack) {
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
  // Half a physics step of slack, as for resets: a stamp that went through a float is up to a
  // nanosecond before its tick (rospy.Time.from_sec truncates), and with a slack of exactly
  // 1e-9 s the double arithmetic could leave it a hair short: the sim then waited for the
  // next tick's command, which a driver blocked in a reset of that tick never sends (world
  // 45 sat 30 s at 33.70 s, every run).
  const double tick = sim_->time() - sim_->config().sim.lockstep - 0.5 / sim_->config().sim.physics_rate;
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
