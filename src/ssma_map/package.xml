<?xml version="1.0"?>
<package format="2">
  <name>ssma_map</name>
  <version>0.1.0</version>
  <description>SSMA mobility map: an OctoMap tree with per-class mobility evidence fused from proprioception, visual BEV probabilities and point clouds; 2D class grid and costmap; map_node.</description>
  <maintainer email="dev@ssma.invalid">SSMA developers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <depend>roscpp</depend>
  <depend>ssma_config</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>sensor_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_eigen</depend>
  <depend>ssma_msgs</depend>
  <depend>octomap</depend>
  <build_depend>eigen</build_depend>
  <build_depend>yaml-cpp</build_depend>
  <build_depend>libopencv-dev</build_depend>
  <test_depend>rostest</test_depend>
  <test_depend>gtest</test_depend>
</package>
