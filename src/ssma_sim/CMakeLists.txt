cmake_minimum_required(VERSION 3.10)
project(ssma_sim)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(catkin REQUIRED COMPONENTS roscpp rosgraph_msgs std_msgs sensor_msgs nav_msgs geometry_msgs
  visualization_msgs diagnostic_msgs tf2_ros tf2_msgs rosbag_storage ssma_msgs)
find_package(Bullet REQUIRED)
find_package(Eigen3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
find_package(OpenGL REQUIRED COMPONENTS OpenGL EGL)

catkin_python_setup()
catkin_package(INCLUDE_DIRS include LIBRARIES ssma_sim_core)

# ROS-free core: world, physics, vehicle, sensors, renderer, config.
add_library(ssma_sim_core
  src/world.cpp
  src/terrain_generator.cpp
  src/physics_world.cpp
  src/raycast_vehicle.cpp
  src/sensor_models.cpp
  src/simulator.cpp
  src/config_loader.cpp
  src/ground_truth_io.cpp
  src/camera_model.cpp
  src/terrain_renderer.cpp
  src/terrain_egl.cpp
  src/terrain_meshes.cpp
  src/terrain_lod.cpp
  src/terrain_programs.cpp)
target_include_directories(ssma_sim_core PUBLIC include ${BULLET_INCLUDE_DIRS} ${EIGEN3_INCLUDE_DIRS})
target_link_libraries(ssma_sim_core PUBLIC ssma_config ${BULLET_LIBRARIES} yaml-cpp ${OpenCV_LIBS} OpenGL::OpenGL OpenGL::EGL)

add_executable(sim_node src/ros/sim_node.cpp src/ros/sim_ros.cpp src/ros/sim_ros_lockstep.cpp src/ros/sim_ros_publish.cpp
  src/ros/bag_recorder.cpp)
target_include_directories(sim_node PRIVATE src/ros ${catkin_INCLUDE_DIRS})
target_link_libraries(sim_node ssma_sim_core ssma_config_ros ${catkin_LIBRARIES})
add_dependencies(sim_node ${catkin_EXPORTED_TARGETS})

# Loopback-only sockets for every process of the workspace (scripts/env.sh preloads it).
add_library(ssma_bind_loopback SHARED src/tools/bind_loopback.c)
set_target_properties(ssma_bind_loopback PROPERTIES LINKER_LANGUAGE C
  LIBRARY_OUTPUT_DIRECTORY ${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_LIB_DESTINATION})
target_link_libraries(ssma_bind_loopback ${CMAKE_DL_LIBS})

add_executable(sim_bench src/tools/sim_bench.cpp)
target_link_libraries(sim_bench ssma_sim_core)
add_executable(render_bench src/tools/render_bench.cpp)
target_link_libraries(render_bench ssma_sim_core)

catkin_install_python(PROGRAMS nodes/driver_node.py DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

if(CATKIN_ENABLE_TESTING)
  catkin_add_gtest(test_ssma_sim_core test/test_world.cpp test/test_vehicle.cpp test/test_config.cpp)
  target_link_libraries(test_ssma_sim_core ssma_sim_core gtest_main)
  target_compile_definitions(test_ssma_sim_core PRIVATE SSMA_CONFIG_DIR="${CMAKE_CURRENT_SOURCE_DIR}/../../config")
  catkin_add_gtest(test_ssma_sim_render test/test_camera_renderer.cpp test/test_renderer_looks.cpp)
  target_link_libraries(test_ssma_sim_render ssma_sim_core gtest_main)
endif()
