<?xml version="1.0"?>
<package format="2">
  <name>ssma_tests</name>
  <version>0.1.0</version>
  <description>System tests of the SSMA workspace: rostest suites across packages.</description>
  <maintainer email="dev@ssma.invalid">SSMA developers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>ssma_sim</exec_depend>
  <exec_depend>ssma_msgs</exec_depend>
  <exec_depend>rostest</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>ssma_map</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
</package>
