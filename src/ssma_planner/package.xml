<?xml version="1.0"?>
<package format="2">
  <name>ssma_planner</name>
  <version>0.1.0</version>
  <description>SSMA planner: a car-like Hybrid A* global planner on the mobility costmap and a timed-elastic-band local planner (Ceres) run at 9 tilt angles in parallel, with a mobility cost term; planner_node.</description>
  <maintainer email="dev@ssma.invalid">SSMA developers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <depend>roscpp</depend>
  <depend>ssma_config</depend>
  <depend>ssma_msgs</depend>
  <depend>std_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>tf2</depend>
  <depend>tf2_ros</depend>
  <depend>actionlib</depend>
  <depend>move_base_msgs</depend>
  <build_depend>eigen</build_depend>
  <build_depend>yaml-cpp</build_depend>
  <build_depend>libopencv-dev</build_depend>
  <build_depend>libceres-dev</build_depend>
  <test_depend>rostest</test_depend>
  <test_depend>gtest</test_depend>
</package>
