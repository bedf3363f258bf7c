<?xml version="1.0"?>
<package format="2">
  <name>ssma_learning</name>
  <version>0.1.0</version>
  <description>SSMA learning: the Go/No-Go labeler (paper eq. 1-5), proprioceptive datasets, the PyTorch LSTM and its trainer. ROS-free core; the rospy layer lives in ssma_learning/ros/.</description>
  <maintainer email="dev@ssma.invalid">SSMA developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <exec_depend>rospy</exec_depend>
  <exec_depend>ssma_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- PyTorch is not a rosdep key: it comes from PyPI through requirements.txt. -->

  <test_depend>python3-pytest</test_depend>
</package>
