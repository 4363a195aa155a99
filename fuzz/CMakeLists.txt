# libFuzzer harnesses for the readers untrusted bytes reach (configure with
# the `fuzz` preset: clang, ASan + UBSan; docs/fuzzing.md runs them).
foreach(harness fuzz_table_csv fuzz_table_hdf5 fuzz_config_toml fuzz_checkpoint)
  add_executable(${harness} ${harness}.cpp)
  target_link_libraries(${harness} PRIVATE tribocal_app tribo::calibration tribo::dem_core)
  target_link_options(${harness} PRIVATE -fsanitize=fuzzer)
endforeach()
add_executable(make_seeds make_seeds.cpp)
target_link_libraries(make_seeds PRIVATE tribo::calibration tribo::dem_core hdf5::hdf5_cpp hdf5::hdf5)
