# The tribocal command-line program. tribocal_app holds the subcommands so that the tests can drive them; main.cpp only parses arguments.
add_library(tribocal_app
  tribocal/simulate_command.cpp
  tribocal/fit_command.cpp
  tribocal/diagnose_command.cpp
  tribocal/export_command.cpp
  tribocal/synthesize_command.cpp
  tribocal/progress.cpp
  tribocal/calibration_command.cpp
  tribocal/output_folder.cpp
  tribocal/plots.cpp
)
target_include_directories(tribocal_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(tribocal_app
  PUBLIC tribo::dem_core tribo::calibration
  PRIVATE nlohmann_json::nlohmann_json)

# The build's identity, part of the response cache's keys (a simulator
# changed since a response was cached must not reuse it): the git
# description of the source at configure time, and the compiler.
execute_process(COMMAND git describe --always --dirty --abbrev=12
                WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE tribocal_git_id
                OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT tribocal_git_id)
  set(tribocal_git_id "unknown")
endif()
target_compile_definitions(tribocal_app PRIVATE
  TRIBOCAL_BUILD_ID="${PROJECT_VERSION} ${tribocal_git_id} ${CMAKE_CXX_COMPILER_ID}-${CMAKE_CXX_COMPILER_VERSION} ${CMAKE_BUILD_TYPE}")

add_executable(tribocal tribocal/main.cpp)
target_link_libraries(tribocal PRIVATE tribocal_app CLI11::CLI11 MPI::MPI_CXX)
