// `tribocal export`: a fitted Delta phi(RH) curve written out on a humidity
// grid, with its 1-sigma and 2-sigma bands from the fit's covariance (the
// delta method), the per-humidity Delta phi it was fitted to, and where it
// came from. It reads the fit's results file (fit.h5) alone.
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace tribo::app {

struct ExportRequest {
  std::string fit_path;           // a fit's output folder or its fit.h5
  std::optional<std::string> form;  // a curve form of the fit; default: the fit's selected curve
  std::string rh_grid;            // "LO:HI:STEP" or "a,b,c" in %; default: the fitted range in 1 % steps
  std::string format;             // csv, json or toml; default: from the output's extension, else csv
  std::string output_path;        // "" : standard output
  bool extrapolate = false;       // allow humidities outside the fitted range
};

struct ExportReport {
  std::string form;
  std::size_t points = 0;
  bool extrapolated = false;      // some grid humidity lies outside the fitted range
  std::string text;               // what was written (also when to standard output)
};

// Throws tribo::InputError / ConfigError (one message naming the file, the
// option and what it allows) and writes nothing then; a file is written
// whole or not at all.
ExportReport RunExport(const ExportRequest& request);

}  // namespace tribo::app
