# tribo::dem_core: particles, contacts, walls, neighbour search, integrator
# and HDF5 output of the vibrated-bed DEM. Knows nothing of calibration.
add_library(tribo_dem_core
  src/bed_config.cpp
  src/capillary_bridge.cpp
  src/cell_list.cpp
  src/charge_commit.cpp
  src/charge_histogram.cpp
  src/charge_mechanisms.cpp
  src/charge_record.cpp
  src/charge_record_writer.cpp
  src/charge_transfer.cpp
  src/contact_field.cpp
  src/container.cpp
  src/field_solver.cpp
  src/hdf5_output.cpp
  src/humidity_curve.cpp
  src/insertion.cpp
  src/isolated_read.cpp
  src/material.cpp
  src/neighbor_list.cpp
  src/p3m_field.cpp
  src/particles.cpp
  src/simulation.cpp
  src/state_archive.cpp
  src/vibration.cpp
  src/wall_charge.cpp
  src/wall_zones.cpp
)
add_library(tribo::dem_core ALIAS tribo_dem_core)
target_include_directories(tribo_dem_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# Installed as tribo::dem_core (cmake/tribocalConfig.cmake).
set_target_properties(tribo_dem_core PROPERTIES EXPORT_NAME dem_core)
target_compile_features(tribo_dem_core PUBLIC cxx_std_20)
target_link_libraries(tribo_dem_core
  PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX
  PRIVATE hdf5::hdf5_cpp hdf5::hdf5 tomlplusplus::tomlplusplus)
# The field solver's sums over its interaction lists (and the charge record's
# event fields) vectorise only when sqrt
# need not set errno and a comparison may not trap (nothing here reads errno
# or enables floating-point traps; the values are the same).
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_source_files_properties(src/field_solver.cpp src/p3m_field.cpp src/charge_record_writer.cpp
                              PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
endif()
