// What `tribocal fit`, `validate` and `diagnose` share in the program: the
// library request made from their options, the output folder staged before
// any bed runs, and the result files written into it.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "output_folder.hpp"
#include "tribo/calibration/forward_runs.hpp"
#include "tribo/calibration/result_schema.hpp"

namespace tribo::app {

struct CalibrationCommand {
  calibration::PreparedCalibration run;
  std::unique_ptr<OutputFolder> folder;  // where the results are staged
};

// The library's request: `request` with the cache folder resolved against
// `output_directory` and this build's identity for the cache keys.
calibration::CalibrationRequest CalibrationRequestOf(calibration::CalibrationRequest request,
                                                      const std::optional<std::string>& cache_directory,
                                                      const std::string& output_directory);

// calibration::PrepareCalibration with the output folder for `outputs` made
// on rank 0 once the inputs (and `check`) passed. Nothing on the other ranks,
// which write no results. `shared`, when given, runs on every rank after the
// forward runs: more bed runs to spread over the ranks (RunGroup::Share).
std::optional<CalibrationCommand> PrepareCommand(
    const calibration::CalibrationRequest& request, const std::string& output_directory,
    const std::vector<std::string>& outputs, bool progress,
    const std::function<void(const calibration::CalibrationInputs&)>& check = {},
    const std::function<void(const calibration::PreparedCalibration&, const calibration::RunGroup&)>& shared = {});

// Every file of `files` into the folder (staged until it commits).
void WriteResultFiles(OutputFolder& folder, const calibration::ResultFiles& files);

}  // namespace tribo::app
