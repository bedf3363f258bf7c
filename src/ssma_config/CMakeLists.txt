cmake_minimum_required(VERSION 3.10)
project(ssma_config)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(catkin REQUIRED COMPONENTS xmlrpcpp)
find_package(yaml-cpp REQUIRED)

catkin_package(INCLUDE_DIRS include LIBRARIES ssma_config ssma_config_ros CATKIN_DEPENDS xmlrpcpp)

# ROS-free: the YAML reader of every core library, and atomic file writes.
add_library(ssma_config src/yaml_reader.cpp src/atomic_file.cpp)
target_include_directories(ssma_config PUBLIC include)
target_link_libraries(ssma_config PUBLIC yaml-cpp)

# For the nodes: their private parameters (XmlRpc) as YAML for the same reader.
add_library(ssma_config_ros src/xmlrpc_yaml.cpp)
target_include_directories(ssma_config_ros PUBLIC include ${catkin_INCLUDE_DIRS})
target_link_libraries(ssma_config_ros PUBLIC ssma_config ${catkin_LIBRARIES})

if(CATKIN_ENABLE_TESTING)
  catkin_add_gtest(test_ssma_config test/test_yaml_reader.cpp)
  target_link_libraries(test_ssma_config ssma_config gtest_main)
endif()
