// `tribocal export`: calibration::ExportCurve on the fit's results file, its
// text to standard output or written whole into the -o file.
#include "export_command.hpp"

#include <iostream>

#include "output_folder.hpp"
#include "tribo/calibration/curve_export.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::app {

calibration::CurveExport RunExport(const ExportRequest& request) {
  const calibration::CurveExport report = calibration::ExportCurve(request.fit_path, request);
  if (request.output_path.empty()) {
    std::cout << report.text;
    return report;
  }
  // Whole or not at all.
  try {
    WriteFileWhole(request.output_path, report.text);
  } catch (const OutputFolder::CommitFailure& e) {
    throw InputError("-o " + request.output_path + ": cannot write there (" + e.reason() + ")");
  } catch (const InputError&) {
    throw InputError("-o " + request.output_path + ": cannot write there");
  }
  return report;
}

}  // namespace tribo::app
