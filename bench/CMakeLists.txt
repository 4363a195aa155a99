# Benchmarks: programs that print their figures and ratios (never timed tests).
# bench/vibrated_bed_4k.py (mechanics against LIGGGHTS) drives the tribocal binary.
add_executable(charging_bench charging_bench.cpp)
target_link_libraries(charging_bench PRIVATE tribocal_app tribo::dem_core)
add_executable(mechanics_bench mechanics_bench.cpp)
target_link_libraries(mechanics_bench PRIVATE tribocal_app tribo::dem_core)
add_executable(reduced_model_bench reduced_model_bench.cpp)
target_link_libraries(reduced_model_bench PRIVATE tribocal_app tribo::calibration tribo::dem_core)
add_executable(recording_bench recording_bench.cpp)
target_link_libraries(recording_bench PRIVATE tribo::calibration tribo::dem_core)
add_executable(diagnose_bench diagnose_bench.cpp)
target_link_libraries(diagnose_bench PRIVATE tribocal_app tribo::calibration tribo::dem_core)
add_executable(diagnosis_rates diagnosis_rates.cpp)
target_link_libraries(diagnosis_rates PRIVATE tribo::calibration tribo::dem_core)
