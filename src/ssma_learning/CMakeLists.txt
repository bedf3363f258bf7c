cmake_minimum_required(VERSION 3.10)
project(ssma_learning)

find_package(catkin REQUIRED)
catkin_python_setup()
catkin_package()

# The tests in test/ are pytest suites (ROS-free), run by pytest directly rather than
# through catkin.

catkin_install_python(PROGRAMS nodes/proprio_node.py nodes/visual_node.py nodes/ssl_node.py
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
