// vo_node: monocular visual odometry, odom -> base_link. See vo_ros.h.
#include <ros/ros.h>

#include "ssma_vo/config_loader.h"
#include "vo_ros.h"

int main(int argc, char** argv) {
  ros::init(argc, argv, "vo");
  ros::NodeHandle nh;
  ros::NodeHandle pnh("~");
  try {
    const ssma_vo::VoParams params = ssma_vo::readVoParams(pnh);  // before the clock: a bad key stops at once
    ros::Time::waitForValid();  // under use_sim_time, until the first /clock
    ssma_vo::VoNode node(nh, params);
    ros::spin();
  } catch (const ssma_vo::ConfigError& e) {
    ROS_FATAL("vo: invalid parameter %s/%s", pnh.getNamespace().c_str(), e.what());
    return 2;
  } catch (const std::exception& e) {
    ROS_FATAL("vo: %s", e.what());
    return 1;
  }
  return 0;
}
