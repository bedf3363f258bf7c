# Tests of the core (gtest): synthetic maps with known obstacles, patches and slopes.
catkin_add_gtest(test_ssma_planner_core test/test_vehicle_model.cpp test/test_global_planner.cpp test/test_teb.cpp)
target_include_directories(test_ssma_planner_core PRIVATE test)
target_link_libraries(test_ssma_planner_core ssma_planner_core gtest_main)
