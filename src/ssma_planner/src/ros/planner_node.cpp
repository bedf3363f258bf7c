// planner_node: the vehicle drives itself to a goal on the mobility map. See planner_ros.h.
#include <ros/ros.h>

#include "planner_ros.h"
#include "ssma_planner/config_loader.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "planner");
  ros::NodeHandle nh;
  ros::NodeHandle pnh("~");
  try {
    const ssma_planner::PlannerParams params = ssma_planner::readPlannerParams(pnh);  // a bad key stops at once
    // No waiting for a valid /clock: a simulator in lockstep holds its clock at 0 until the
    // ready message start() sends.
    ssma_planner::PlannerNode node(nh, params);
    node.start(200.0);  // s of wall time: below navigate.launch's lockstep_start_timeout for the camera chain
    ros::spin();
  } catch (const ssma_planner::ConfigError& e) {
    ROS_FATAL("planner: invalid parameter %s/%s", pnh.getNamespace().c_str(), e.what());
    return 2;
  } catch (const std::exception& e) {
    ROS_FATAL("planner: %s", e.what());
    return 1;
  }
  return 0;
}
