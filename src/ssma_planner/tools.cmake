# Offline tools: the planner's benchmark.
add_executable(bench_planner src/tools/bench_planner.cpp)
target_link_libraries(bench_planner ssma_planner_core)
