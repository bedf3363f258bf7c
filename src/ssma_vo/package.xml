<?xml version="1.0"?>
<package format="2">
  <name>ssma_vo</name>
  <version>0.1.0</version>
  <description>SSMA monocular visual odometry ("SLAM-lite"): KLT corners, two-view initialisation, PnP tracking, a Ceres sliding-window bundle adjustment, metric scale from the camera's height over the ground; vo_node and the offline vo_run.</description>
  <maintainer email="dev@ssma.invalid">SSMA developers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <depend>roscpp</depend>
  <depend>ssma_config</depend>
  <depend>ssma_msgs</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_eigen</depend>
  <depend>cv_bridge</depend>
  <build_depend>eigen</build_depend>
  <build_depend>yaml-cpp</build_depend>
  <build_depend>libopencv-dev</build_depend>
  <build_depend>libceres-dev</build_depend>
  <test_depend>rostest</test_depend>
  <test_depend>gtest</test_depend>
</package>
