// `tribocal synthesize --config BED.toml ...`: an experiment table made by
// the full simulator from the config's [charging.humidity_curve] (the truth),
// with seeded noise, and its answer key in a separate JSON file.
#pragma once

#include <optional>
#include <string>

#include "tribo/calibration/synthetic_table.hpp"

namespace tribo::app {

struct SynthesizeRequest {
  std::string config_path;
  std::string table_path;        // the CSV written
  std::string answer_key_path;   // the JSON written: the true Delta phi at each humidity
  calibration::SyntheticTableOptions table;
  std::optional<int> threads;    // replaces run.threads (0: all cores)
  bool progress = true;
};

// Writes both files only when every run succeeded (temporary files, then
// rename). Throws ConfigError / InputError.
void RunSynthesize(const SynthesizeRequest& request);

}  // namespace tribo::app
