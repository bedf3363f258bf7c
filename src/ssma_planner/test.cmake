# Tests of the core (gtest): synthetic maps with known obstacles, patches and slopes.
catkin_add_gtest(test_ssma_planner_core test/test_vehicle_model.cpp test/test_global_planner.cpp test/test_teb.cpp)
target_include_directories(test_ssma_planner_core PRIVATE test)
target_link_libraries(test_ssma_planner_core ssma_planner_core gtest_main)

# config/planner.yaml and the files the launch loads beside it; the stuck recovery.
catkin_add_gtest(test_ssma_planner_config test/test_planner_config.cpp src/ros/planner_node_config.cpp)
target_include_directories(test_ssma_planner_config PRIVATE src/ros)
target_link_libraries(test_ssma_planner_config ssma_planner_core gtest_main)
target_compile_definitions(test_ssma_planner_config PRIVATE SSMA_CONFIG_DIR="${CMAKE_CURRENT_SOURCE_DIR}/../../config")
