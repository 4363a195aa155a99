// The bed config (the TOML file every `tribocal` command takes) read into the
// DEM core's plain structs, so that any program built on the library loads the
// same files. Every error names the file, the line (when the key is in the file), the key,
// the allowed range and the value received.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "tribo/dem/charge_mechanisms.hpp"
#include "tribo/dem/hdf5_output.hpp"
#include "tribo/dem/humidity_curve.hpp"
#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::dem {

struct BedOutputOptions {
  std::string directory = "results/simulate";  // created if missing; must be writable
  double sample_interval_s = 4.0e-4;           // time-series sampling, >= time step
  double snapshot_interval_s = 0.01;           // particle snapshots; 0 = none
  bool plot = true;                            // write bed.png with gnuplot
  // Charge histograms in charge.h5 (charging runs): this many equal bins over
  // [-limit, +limit]; limit 0 means 2 |q_sat| of the largest sphere.
  int charge_histogram_bins = 64;              // in [1, 100000]
  double charge_histogram_limit_C = 0.0;       // 0 (automatic) or > 0
  // Wall-clock seconds between checkpoints (at the next time-series sample);
  // 0: none (an interrupting SIGINT/SIGTERM still writes one). >= 0.
  double checkpoint_interval_s = 300.0;
};

struct BedConfig {
  std::string source_path;                 // the TOML file read
  std::string source_text;                 // its bytes as read (what identifies the bed in cache keys)
  dem::SimulationOptions simulation;
  dem::InsertionOptions insertion;
  std::string insertion_method = "random";  // "random" or "file"
  std::string particle_file;               // for method = "file", relative to the config
  double radius_m = 0.5e-3;                // for a monodisperse bed and for files without radii
  // particles.mass_loading_g when the bed is given by mass: insertion.count is
  // then the nearest integer (>= 1) to the mass over mean_sphere_mass_kg.
  std::optional<double> mass_loading_g;
  // Mean sphere mass of the radius distribution (random insertion; 0 for a
  // particle file, whose spheres are known only when it is read).
  double mean_sphere_mass_kg = 0.0;
  // charging.relative_humidity_percent and the [charging.humidity_curve] that
  // turned it into simulation.charging.work_function_difference_eV; both
  // empty when Delta phi was given directly.
  std::optional<double> relative_humidity_percent;
  std::optional<dem::HumidityCurve> humidity_curve;
  // The [charging.<keyword>] mechanisms as given (their humidity laws); at
  // the run's humidity they are simulation.charging.mechanisms.
  std::vector<dem::MechanismSetting> mechanisms;
  double settle_time_s = 0.05;             // vibration off, >= 0
  double vibration_time_s = 0.1;           // vibration on, >= 0
  BedOutputOptions output;
  dem::RunAttributes attributes;           // every key as given, for the result files
  std::map<std::string, int> key_lines;    // line of each dotted key given in the file

  // "file:line" of a dotted key (just "file" when the key was not given).
  std::string Where(const std::string& dotted_key) const;
  // `message` prefixed with the location of the dotted key it starts with.
  std::string Locate(const std::string& message) const;
};

// Throws ConfigError.
BedConfig ReadBedConfig(const std::string& path);

}  // namespace tribo::dem
