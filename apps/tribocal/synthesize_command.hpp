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
  // Finished runs are kept here, so that a killed synthesize goes on
  // without redoing them. Default: the hidden folder .NAME.runs beside the
  // table, removed once the table is written; a folder given here is kept.
  std::optional<std::string> cache_directory;
  bool progress = true;
};

struct SynthesizeReport {
  int runs = 0;
  int from_cache = 0;  // runs found in the cache (of a killed or earlier synthesize)
  bool wrote_files = true;  // false on the ranks other than 0
};

// Writes both files only when every run succeeded (temporary files, then
// rename). Throws ConfigError / InputError.
SynthesizeReport RunSynthesize(const SynthesizeRequest& request);

}  // namespace tribo::app
