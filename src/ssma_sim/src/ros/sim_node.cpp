// sim_node: the SSMA simulator (world, TRACER X, sensors, /clock). See sim_ros.h.
#include <ros/ros.h>

#include "sim_ros.h"
#include "ssma_sim/config_loader.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "sim");
  ros::NodeHandle nh;
  ros::NodeHandle pnh("~");
  try {
    ssma_sim::SimNode node(nh, pnh);
    node.run();
  } catch (const ssma_sim::ConfigError& e) {
    ROS_FATAL("sim: invalid parameter %s/%s", pnh.getNamespace().c_str(), e.what());
    return 2;
  } catch (const std::exception& e) {
    ROS_FATAL("sim: %s", e.what());
    return 1;
  }
  return 0;
}
