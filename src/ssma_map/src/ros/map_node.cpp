// map_node: the SSMA mobility map (OctoMap with mobility classes). See map_ros.h.
#include <ros/ros.h>

#include "map_ros.h"
#include "ssma_map/config_loader.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "map");
  ros::NodeHandle nh;
  ros::NodeHandle pnh("~");
  try {
    ros::Time::waitForValid();  // under use_sim_time, until the first /clock
    ssma_map::MapNode node(nh, pnh);
    ros::spin();
  } catch (const ssma_map::ConfigError& e) {
    ROS_FATAL("map: invalid parameter %s/%s", pnh.getNamespace().c_str(), e.what());
    return 2;
  } catch (const std::exception& e) {
    ROS_FATAL("map: %s", e.what());
    return 1;
  }
  return 0;
}
