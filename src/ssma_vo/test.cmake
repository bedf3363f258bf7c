# Tests of the core (gtest): synthetic scenes with known motion.
catkin_add_gtest(test_ssma_vo_core test/test_visual_odometry.cpp test/test_ground_plane.cpp)
target_include_directories(test_ssma_vo_core PRIVATE src test)
target_link_libraries(test_ssma_vo_core ssma_vo_core gtest_main)
