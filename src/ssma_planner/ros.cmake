# planner_node (src/ros/). planner_node_config.cpp is ROS-free: the config test reads
# config/planner.yaml knowing the node's keys.
add_executable(planner_node src/ros/planner_node.cpp src/ros/planner_ros.cpp src/ros/planner_node_config.cpp)
target_include_directories(planner_node PRIVATE src/ros ${catkin_INCLUDE_DIRS})
target_link_libraries(planner_node ssma_planner_core ssma_config_ros yaml-cpp ${OpenCV_LIBS} ${catkin_LIBRARIES})
add_dependencies(planner_node ${catkin_EXPORTED_TARGETS})
