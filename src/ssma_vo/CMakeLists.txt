cmake_minimum_required(VERSION 3.10)
project(ssma_vo)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(catkin REQUIRED COMPONENTS roscpp std_msgs sensor_msgs nav_msgs geometry_msgs
  diagnostic_msgs tf2_ros tf2_eigen cv_bridge ssma_msgs)
find_package(Eigen3 REQUIRED)
find_package(Ceres REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs video calib3d features2d)

catkin_package(INCLUDE_DIRS include LIBRARIES ssma_vo_core)

# ROS-free core: frames in, poses out.
add_library(ssma_vo_core
  src/camera.cpp
  src/config.cpp
  src/frame_checks.cpp
  src/feature_tracker.cpp
  src/two_view.cpp
  src/ground_plane.cpp
  src/local_ba.cpp
  src/visual_odometry.cpp
  src/vo_mapping.cpp
  src/config_loader.cpp
  src/trajectory_io.cpp)
target_include_directories(ssma_vo_core PUBLIC include ${EIGEN3_INCLUDE_DIRS} PRIVATE src)
target_link_libraries(ssma_vo_core PUBLIC ssma_config ${OpenCV_LIBS} Ceres::ceres yaml-cpp)

# The ROS node (src/ros/) and the offline tools (src/tools/): their own files.
include(ros.cmake OPTIONAL)
include(tools.cmake OPTIONAL)

if(CATKIN_ENABLE_TESTING)
  include(test.cmake OPTIONAL)
endif()
