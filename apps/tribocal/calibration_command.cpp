// The shared part of the calibration commands (calibration_command.hpp).
#include "calibration_command.hpp"

#include "progress.hpp"
#include "tribo/calibration/result_tables.hpp"
#include "tribo/calibration/run_group.hpp"

namespace tribo::app {

calibration::CalibrationRequest CalibrationRequestOf(calibration::CalibrationRequest request,
                                                      const std::optional<std::string>& cache_directory,
                                                      const std::string& output_directory) {
  request.cache_directory = calibration::CacheDirectory(cache_directory, output_directory);
  // The build's identity (apps/CMakeLists.txt): a simulator changed since a
  // response was cached must not reuse it.
  request.build_id = TRIBOCAL_BUILD_ID;
  return request;
}

std::optional<CalibrationCommand> PrepareCommand(
    const calibration::CalibrationRequest& request, const std::string& output_directory,
    const std::vector<std::string>& outputs, bool progress,
    const std::function<void(const calibration::CalibrationInputs&)>& check,
    const std::function<void(const calibration::PreparedCalibration&, const calibration::RunGroup&)>& shared) {
  const calibration::RunGroup group = calibration::RunGroup::World();
  ProgressBars bars(progress);
  CalibrationCommand command;
  command.run = calibration::PrepareCalibration(request, group, bars, [&](const calibration::CalibrationInputs& in) {
    if (check) check(in);
    if (group.is_root()) command.folder = std::make_unique<OutputFolder>(output_directory, outputs);
  });
  if (shared) shared(command.run, group);
  if (!group.is_root()) return std::nullopt;
  return command;
}

void WriteResultFiles(OutputFolder& folder, const calibration::ResultFiles& files) {
  for (const auto& [name, text] : files.texts) WriteText(folder.File(name), text);
  calibration::WriteResultsHdf5(folder.File(files.hdf5_name).string(), files.hdf5_attributes, files.hdf5_tables);
}

}  // namespace tribo::app
