// What the calibration commands (fit, validate, diagnose) read, checked before
// any bed is simulated: the experiment table, the bed config and the bed it
// makes, and how long each bed condition of the table must run.
#pragma once

#include <map>
#include <optional>
#include <string>

#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/experiment_table.hpp"
#include "tribo/dem/bed_config.hpp"

namespace tribo::calibration {

// What a calibration run is asked to do (the options fit, validate and
// diagnose share).
struct CalibrationRequest {
  std::string table_path;                // an experiment table (CSV or HDF5)
  std::string config_path;               // the bed config (dem::ReadBedConfig)
  // Simulated responses and records are kept here and reused; "" keeps none
  // (CacheDirectory gives the default).
  std::string cache_directory;
  std::optional<int> threads;            // replaces run.threads (0: all cores; in [0, 1024])
  // "coupled": the DEM's responses at 1 eV, scaled by Delta phi; "reduced":
  // the charge model replayed on each run's record (reduced_kinetics.hpp).
  std::string forward_model = "coupled";
  // Packings per bed condition (insertion seeds seed, seed + 1, ...): the
  // forward model is their mean, their variance a model variance. In [1, 100].
  int realizations = 1;
  SigmaOptions sigma;                    // for a table without a sigma column
  // Identifies the simulator's build in the cache keys (a response cached by
  // another build is not reused).
  std::string build_id;
};

struct CalibrationInputs {
  ExperimentTable table;
  std::string table_text;                // the table file's bytes, for the results' record
  dem::BedConfig config;
  DemBed bed;
  std::map<BedCondition, double> longest_time_s;  // per bed condition of the table
};

// Reads the table and the config and checks them and the request: a random
// insertion, charging on, no electrostatic forces, a known forward model,
// realizations in range, a reading after time 0 at every humidity, and every
// bed condition's run (CheckResponseRun, its spheres inserted once). Throws
// tribo::ConfigError / InputError naming the file and line.
CalibrationInputs ReadCalibrationInputs(const CalibrationRequest& request);

// The cache folder of a run writing into `output_directory`: `requested`, or
// OUTPUT/responses when none is; "" (no cache) for "none".
std::string CacheDirectory(const std::optional<std::string>& requested, const std::string& output_directory);

// Makes `dir` if needed and checks that a file can be written in it
// (InputError naming --cache and `what` otherwise); nothing for "". `rank`
// keeps the probes of several MPI ranks apart.
void ProbeWritableFolder(const std::string& dir, const std::string& what, int rank);

}  // namespace tribo::calibration
