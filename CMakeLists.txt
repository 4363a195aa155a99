# tribocal: calibration of tribocharging work-function differences against
# vibrated-bed recordings, with an embedded DEM simulation as forward model.
cmake_minimum_required(VERSION 3.22)
project(tribocal VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TRIBOCAL_BUILD_TESTS "Build the GoogleTest suites" ON)
option(TRIBOCAL_BUILD_BENCH "Build the benchmark programs under bench/" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(HDF5 REQUIRED COMPONENTS C CXX)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Ceres REQUIRED)
find_package(NLopt REQUIRED)
find_package(MPI REQUIRED COMPONENTS CXX)

add_subdirectory(dem_core)
add_subdirectory(calibration)
add_subdirectory(apps)
if(TRIBOCAL_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(TRIBOCAL_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
