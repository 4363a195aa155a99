# GoogleTest suites, one per header: tests/<library>/<concept>_test.cc.
# Labels: unit (fast, analytic checks), integration (whole runs, under a
# minute), slow (long physics runs; excluded by default: ctest -L slow).
include(GoogleTest)

# Suites whose runs use two OpenMP threads: ctest counts them as two
# processors, so that `ctest -j2` on two cores does not run a second test
# beside them (four spinning threads on two cores slow both several-fold).
set(tribo_two_thread_tests app_default_fit_test app_diagnose_cli_test)

# tribo_add_test(<name> <label> <sources...>)
function(tribo_add_test name label)
  set(processors 1)
  if(name IN_LIST tribo_two_thread_tests OR label STREQUAL "slow")
    set(processors 2)
  endif()
  add_executable(${name} ${ARGN})
  # HDF5 so that the tests can read the result files back.
  target_link_libraries(${name} PRIVATE tribocal_app tribo::calibration tribo::dem_core GTest::gtest_main hdf5::hdf5_cpp hdf5::hdf5)
  target_compile_definitions(${name} PRIVATE
    TRIBOCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    TRIBOCAL_BINARY="$<TARGET_FILE:tribocal>"
    # Bed records the diagnosis tests share (kept between runs of the suite).
    TRIBOCAL_TEST_CACHE_DIR="${CMAKE_BINARY_DIR}/test_cache")
  add_dependencies(${name} tribocal)
  gtest_discover_tests(${name} PROPERTIES LABELS ${label} PROCESSORS ${processors} DISCOVERY_TIMEOUT 60)
endfunction()

file(GLOB dem_unit_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/dem_core/*_test.cc)
foreach(source ${dem_unit_tests})
  get_filename_component(stem ${source} NAME_WE)
  tribo_add_test(dem_${stem} unit ${source})
endforeach()

file(GLOB calibration_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/calibration/*_test.cc)
foreach(source ${calibration_tests})
  get_filename_component(stem ${source} NAME_WE)
  tribo_add_test(calibration_${stem} unit ${source})
endforeach()

file(GLOB app_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/apps/*_test.cc)
foreach(source ${app_tests})
  get_filename_component(stem ${source} NAME_WE)
  tribo_add_test(app_${stem} integration ${source})
endforeach()

file(GLOB slow_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/slow/*_test.cc)
foreach(source ${slow_tests})
  get_filename_component(stem ${source} NAME_WE)
  tribo_add_test(slow_${stem} slow ${source})
endforeach()

# The installed package: a small program configured and built against it.
add_test(NAME Install.AConsumerBuildsAgainstTheInstalledPackage
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.sh ${CMAKE_BINARY_DIR})
set_tests_properties(Install.AConsumerBuildsAgainstTheInstalledPackage PROPERTIES LABELS integration)
