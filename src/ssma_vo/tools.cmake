# Offline tools of the visual odometry (no ROS): vo_run runs the core over an image folder.
# vo_node_config.cpp is ROS-free: --config reads config/vo.yaml knowing the node's keys.
add_executable(vo_run src/tools/vo_run.cpp src/tools/image_sequence.cpp src/ros/vo_node_config.cpp)
target_include_directories(vo_run PRIVATE src/ros)
target_link_libraries(vo_run ssma_vo_core)
