// `tribocal simulate CONFIG.toml`: settle and vibrate one bed, then write the
// time series (HDF5 + CSV), snapshots (HDF5 + XDMF), summary.json and a plot.
#pragma once

#include <optional>
#include <string>

#include "simulate_config.hpp"

namespace tribo::app {

struct SimulateOverrides {
  std::optional<std::string> output_directory;  // replaces output.directory
  std::optional<int> threads;                   // replaces run.threads
  bool progress = true;                         // draw the progress bar
  bool plot = true;                             // false: skip bed.png even if the config asks
};

// Timing of the vibration phase, for benchmarks and the summary.
struct SimulateReport {
  std::string output_directory;
  long num_particles = 0;
  long settle_steps = 0;
  long vibration_steps = 0;
  double settle_wall_s = 0.0;
  double vibration_wall_s = 0.0;
  double particle_steps_per_s = 0.0;   // vibration phase
  long neighbor_builds_vibration = 0;
  std::size_t memory_bytes = 0;        // the simulation's own arrays
  long peak_rss_kib = 0;               // whole process, getrusage
};

// Runs the whole command. Output files appear only when the run succeeded:
// everything is written to a hidden staging folder, then moved in place.
SimulateReport RunSimulate(const SimulateConfig& config, const SimulateOverrides& overrides);

}  // namespace tribo::app
