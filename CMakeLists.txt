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
option(TRIBOCAL_BUILD_FUZZ "Build the libFuzzer harnesses under fuzz/ (clang; the fuzz preset)" OFF)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(HDF5 REQUIRED COMPONENTS C CXX)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Ceres REQUIRED)
find_package(NLopt REQUIRED)
find_package(MPI REQUIRED COMPONENTS CXX)

include(GNUInstallDirs)
add_subdirectory(dem_core)
add_subdirectory(calibration)
add_subdirectory(apps)
if(TRIBOCAL_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(TRIBOCAL_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()

# `cmake --install`: the tribocal program, the two libraries with their
# headers, and a CMake package (find_package(tribocal) gives tribo::dem_core
# and tribo::calibration).
include(CMakePackageConfigHelpers)
install(TARGETS tribo_dem_core tribo_calibration EXPORT tribocalTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS tribocal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY dem_core/include/ calibration/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT tribocalTargets NAMESPACE tribo:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tribocal)
configure_package_config_file(cmake/tribocalConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/tribocalConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tribocal)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/tribocalConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/tribocalConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/tribocalConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tribocal)

if(TRIBOCAL_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
