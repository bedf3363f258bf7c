cmake_minimum_required(VERSION 3.10)
project(ssma_planner)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(catkin REQUIRED COMPONENTS roscpp std_msgs nav_msgs geometry_msgs diagnostic_msgs tf2 tf2_ros
  actionlib move_base_msgs ssma_msgs ssma_config)
find_package(Eigen3 REQUIRED)
find_package(Ceres REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(yaml-cpp REQUIRED)

catkin_package(INCLUDE_DIRS include LIBRARIES ssma_planner_core)

# ROS-free core: a map and a goal in, a path, tilt passes and a command out.
add_library(ssma_planner_core
  src/config.cpp
  src/vehicle_model.cpp
  src/planning_map.cpp
  src/global_planner.cpp
  src/teb.cpp
  src/tilt_planner.cpp
  src/recovery.cpp
  src/config_loader.cpp)
target_include_directories(ssma_planner_core PUBLIC include ${EIGEN3_INCLUDE_DIRS})
target_link_libraries(ssma_planner_core PUBLIC ssma_config ${OpenCV_LIBS} Ceres::ceres Threads::Threads)

# The ROS node (src/ros/) and the offline tools (src/tools/): their own files.
include(ros.cmake OPTIONAL)
include(tools.cmake OPTIONAL)

if(CATKIN_ENABLE_TESTING)
  include(test.cmake OPTIONAL)
endif()
