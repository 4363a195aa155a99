# tribo::calibration: experiment tables, forward models (spread over MPI
# ranks), Ceres (and NLopt) fits of Delta phi per humidity, Delta phi(RH) curves,
# validation, diagnosis and the calibration loop with its result files. Uses
# dem_core; dem_core knows nothing of it.
add_library(tribo_calibration
  src/calibration_inputs.cpp
  src/candidate_fit.cpp
  src/curve_export.cpp
  src/dem_correction.cpp
  src/dem_response.cpp
  src/diagnosis.cpp
  src/diagnosis_candidate.cpp
  src/diagnosis_layout.cpp
  src/diagnosis_report.cpp
  src/diagnosis_verdict.cpp
  src/diagnosis_weights.cpp
  src/error_model.cpp
  src/experiment_table.cpp
  src/fidelity_check.cpp
  src/fit_delta_phi.cpp
  src/forward_model.cpp
  src/forward_runs.cpp
  src/holdout_validation.cpp
  src/humidity_curve_fit.cpp
  src/laboratory_noise.cpp
  src/mechanics_candidates.cpp
  src/mechanics_fit.cpp
  src/mechanism_detectability.cpp
  src/model_variance.cpp
  src/reduced_kinetics.cpp
  src/residual_map.cpp
  src/response_cache.cpp
  src/result_schema.cpp
  src/result_tables.cpp
  src/run_group.cpp
  src/statistics.cpp
  src/synthetic_table.cpp
  src/work_function_fit.cpp
)
add_library(tribo::calibration ALIAS tribo_calibration)
target_include_directories(tribo_calibration PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# Installed as tribo::calibration (cmake/tribocalConfig.cmake).
set_target_properties(tribo_calibration PROPERTIES EXPORT_NAME calibration)
target_compile_features(tribo_calibration PUBLIC cxx_std_20)
target_link_libraries(tribo_calibration
  PUBLIC tribo::dem_core
  PRIVATE Ceres::ceres NLopt::nlopt MPI::MPI_CXX hdf5::hdf5_cpp hdf5::hdf5
          # header-only: the JSON records of result_schema; not needed by consumers
          $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
# GCC 12 reports array bounds inside Ceres' Jet arithmetic (ceres/jet.h) for
# the auto-differentiated curve residuals; the accesses are Ceres' own and in
# bounds (the warning is a known false positive of -Warray-bounds on SSE code).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(src/humidity_curve_fit.cpp PROPERTIES COMPILE_OPTIONS "-Wno-array-bounds")
endif()
