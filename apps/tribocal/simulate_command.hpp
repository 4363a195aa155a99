// `tribocal simulate CONFIG.toml`: settle and vibrate one bed, then write the
// time series (HDF5 + CSV), snapshots (HDF5 + XDMF), summary.json and a plot.
#pragma once

#include <optional>
#include <stdexcept>
#include <string>

#include "tribo/dem/bed_config.hpp"

namespace tribo::app {

struct SimulateOverrides {
  std::optional<std::string> output_directory;  // replaces output.directory
  std::optional<int> threads;                   // replaces run.threads
  bool progress = true;                         // draw the progress bar
  bool plot = true;                             // false: skip bed.png even if the config asks
  // Continue the interrupted run whose checkpoint is in the output folder
  // (from the start when there is none).
  bool resume = false;
};

// Thrown when SIGINT or SIGTERM stopped the run: a checkpoint was written
// and `tribocal simulate ... --resume` goes on from it.
class RunInterrupted : public std::runtime_error {
 public:
  RunInterrupted(const std::string& what, int signal) : std::runtime_error(what), signal_(signal) {}
  int signal() const { return signal_; }

 private:
  int signal_;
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
  long resumed_from_step = -1;         // the checkpoint's step, or -1 for a run from the start
  long checkpoints_written = 0;        // by this process
  // --resume found the run had ended and only finished moving its results
  // into place (the other figures are then not filled in).
  bool already_complete = false;
};

// Runs the whole command. Output files appear only when the run succeeded:
// everything is written to the hidden run folder OUT/.partial, then moved
// in place. That folder also holds the run's checkpoint (written every
// output.checkpoint_interval_s of wall time and on SIGINT/SIGTERM) and its
// frames; it stays when the run is killed or interrupted, so that
// overrides.resume can continue it bit for bit, and goes when the run ends.
SimulateReport RunSimulate(const dem::BedConfig& config, const SimulateOverrides& overrides);

}  // namespace tribo::app
