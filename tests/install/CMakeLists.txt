# A consumer of the installed package (tests/install/check_install.sh): the
# libraries and the bed-config reader, found with find_package(tribocal).
cmake_minimum_required(VERSION 3.22)
project(tribocal_consumer LANGUAGES C CXX)
find_package(tribocal 0.1 REQUIRED)
add_executable(consumer consumer.cpp)
target_link_libraries(consumer PRIVATE tribo::calibration tribo::dem_core)
