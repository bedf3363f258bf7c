cmake_minimum_required(VERSION 3.10)
project(ssma_map)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(catkin REQUIRED COMPONENTS roscpp std_msgs std_srvs sensor_msgs nav_msgs geometry_msgs
  visualization_msgs diagnostic_msgs tf2_ros tf2_eigen ssma_msgs)
find_package(octomap REQUIRED)
find_package(Eigen3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)

catkin_package(INCLUDE_DIRS include LIBRARIES ssma_map_core)

# ROS-free core: MobilityOcTree, point-cloud insertion, fusion, 2D products, config.
add_library(ssma_map_core
  src/mobility_octree.cpp
  src/morton.cpp
  src/point_cloud_integrator.cpp
  src/mobility_map.cpp
  src/map_products.cpp
  src/class_grid.cpp
  src/config_loader.cpp)
target_include_directories(ssma_map_core PUBLIC include ${OCTOMAP_INCLUDE_DIRS} ${EIGEN3_INCLUDE_DIRS})
target_link_libraries(ssma_map_core PUBLIC ssma_config ${OCTOMAP_LIBRARIES} yaml-cpp ${OpenCV_LIBS})

add_executable(map_node src/ros/map_node.cpp src/ros/map_ros.cpp src/ros/map_ros_outputs.cpp src/ros/map_ros_config.cpp)
target_include_directories(map_node PRIVATE src/ros ${catkin_INCLUDE_DIRS})
target_link_libraries(map_node ssma_map_core ssma_config_ros ${catkin_LIBRARIES})
add_dependencies(map_node ${catkin_EXPORTED_TARGETS})

# map_ros_config.cpp is ROS-free: the bench reads config/map.yaml knowing map_node's keys.
add_executable(map_bench src/tools/map_bench.cpp src/ros/map_ros_config.cpp)
target_include_directories(map_bench PRIVATE src/ros)
target_link_libraries(map_bench ssma_map_core)

if(CATKIN_ENABLE_TESTING)
  catkin_add_gtest(test_ssma_map_core test/test_mobility_octree.cpp test/test_mobility_map.cpp
    test/test_point_cloud.cpp test/test_config.cpp test/test_map_file_kill.cpp src/ros/map_ros_config.cpp)
  target_include_directories(test_ssma_map_core PRIVATE src/ros)
  target_link_libraries(test_ssma_map_core ssma_map_core gtest_main)
  target_compile_definitions(test_ssma_map_core PRIVATE SSMA_CONFIG_DIR="${CMAKE_CURRENT_SOURCE_DIR}/../../config")
endif()
