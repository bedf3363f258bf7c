# vo_node (src/ros/). vo_node_config.cpp is ROS-free: the config test reads config/vo.yaml
# knowing the node's keys.
add_executable(vo_node src/ros/vo_node.cpp src/ros/vo_ros.cpp src/ros/vo_ros_worker.cpp src/ros/vo_node_config.cpp)
target_include_directories(vo_node PRIVATE src/ros ${catkin_INCLUDE_DIRS})
target_link_libraries(vo_node ssma_vo_core ssma_config_ros ${catkin_LIBRARIES})
add_dependencies(vo_node ${catkin_EXPORTED_TARGETS})

