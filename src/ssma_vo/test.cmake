# Tests of the core (gtest): synthetic scenes with known motion.
catkin_add_gtest(test_ssma_vo_core test/test_visual_odometry.cpp test/test_ground_plane.cpp)
target_include_directories(test_ssma_vo_core PRIVATE src test)
target_link_libraries(test_ssma_vo_core ssma_vo_core gtest_main)

# config/vo.yaml against VoConfig's defaults and the node's keys; malformed values named.
catkin_add_gtest(test_ssma_vo_config test/test_vo_config.cpp src/ros/vo_node_config.cpp)
target_include_directories(test_ssma_vo_config PRIVATE src/ros)
target_link_libraries(test_ssma_vo_config ssma_vo_core gtest_main)
target_compile_definitions(test_ssma_vo_config PRIVATE SSMA_CONFIG_DIR="${CMAKE_CURRENT_SOURCE_DIR}/../../config")
