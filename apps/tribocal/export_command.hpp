// `tribocal export`: a fitted Delta phi(RH) curve written out on a humidity
// grid, with its 1-sigma and 2-sigma bands from the fit's covariance (the
// delta method), the per-humidity Delta phi it was fitted to, and where it
// came from. It reads the fit's results file (fit.h5) alone.
#pragma once

#include <string>

#include "tribo/calibration/curve_export.hpp"

namespace tribo::app {

// The curve's options (--form, --rh, --format, -o, --extrapolate) and the fit.
struct ExportRequest : calibration::CurveExportOptions {
  std::string fit_path;           // a fit's output folder or its fit.h5
};

// Throws tribo::InputError / ConfigError (one message naming the file, the
// option and what it allows) and writes nothing then; a file is written
// whole or not at all (WriteFileWhole). Without -o the text goes to standard output.
calibration::CurveExport RunExport(const ExportRequest& request);

}  // namespace tribo::app
