cmake_minimum_required(VERSION 3.10)
project(ssma_tests)
find_package(catkin REQUIRED)
catkin_package()
# The suites in rostest/ are run by scripts/run_tests.sh (make test).
