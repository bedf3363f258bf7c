cmake_minimum_required(VERSION 3.10)
project(ssma_eval)

find_package(catkin REQUIRED)
catkin_python_setup()
catkin_package()

catkin_install_python(PROGRAMS nodes/snapshot_node.py nodes/map_snapshot_node.py
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

# The tests in test/ are pytest suites (ROS-free apart from the rosbag API), run by
# pytest directly rather than through catkin.
