# Offline tools of the visual odometry (no ROS): vo_run runs the core over an image folder.
add_executable(vo_run src/tools/vo_run.cpp src/tools/image_sequence.cpp)
target_link_libraries(vo_run ssma_vo_core)
