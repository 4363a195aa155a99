// A fitted Delta phi(RH) curve written out on a humidity grid (`tribocal
// export`), with its 1- and 2-sigma bands from the fit's covariance (the delta
// method), the per-humidity Delta phi it was fitted to, and where it came
// from. It reads the fit's results file alone (ReadFitResults, ReadFitCurve).
#pragma once

#include <cstddef>
#include <optional>
#include <string>

namespace tribo::calibration {

struct CurveExportOptions {
  std::optional<std::string> form;  // a curve form of the fit; default: the fit's selected curve
  std::string rh_grid;              // "LO:HI:STEP" or "a,b,c" in %; default: the fitted range in 1 % steps
  std::string format;               // csv, json or toml; default: from output_path's extension, else csv
  std::string output_path;          // where the text goes ("" : standard output); only its extension is used here
  bool extrapolate = false;         // allow humidities outside the fitted range
};

struct CurveExport {
  std::string form;
  std::size_t points = 0;
  bool extrapolated = false;        // some grid humidity lies outside the fitted range
  std::string text;                 // the CSV, JSON or TOML
};

// `fit_path`: a fit's output folder or its fit.h5. Throws tribo::InputError /
// ConfigError with one message naming the file, the option and what it allows.
CurveExport ExportCurve(const std::string& fit_path, const CurveExportOptions& options);

}  // namespace tribo::calibration
