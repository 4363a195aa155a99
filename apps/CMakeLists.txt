# The tribocal command-line program. tribocal_app holds the config reading and
# the subcommands so that the tests can drive them; main.cpp only parses arguments.
add_library(tribocal_app
  tribocal/simulate_config.cpp
  tribocal/simulate_command.cpp
  tribocal/fit_command.cpp
  tribocal/synthesize_command.cpp
  tribocal/progress.cpp
)
target_include_directories(tribocal_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(tribocal_app
  PUBLIC tribo::dem_core tribo::calibration
  PRIVATE tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json)

add_executable(tribocal tribocal/main.cpp)
target_link_libraries(tribocal PRIVATE tribocal_app CLI11::CLI11 MPI::MPI_CXX)
