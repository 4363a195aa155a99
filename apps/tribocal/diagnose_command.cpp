// `tribocal diagnose`: the request made from the options, then the calibration
// library (the reduced forward model, calibration::Diagnose, and the coupled
// DEM's check and correction of the chosen model) and its result files,
// staged in the output folder with the plots.
#include "diagnose_command.hpp"

#include <iostream>
#include <memory>

#include "calibration_command.hpp"
#include "plots.hpp"
#include "progress.hpp"
#include "tribo/calibration/dem_correction.hpp"
#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"

namespace tribo::app {

DiagnoseReport RunDiagnose(const DiagnoseRequest& request) {
  calibration::CheckBaselineBed(dem::ReadBedConfig(request.calibration.config_path));
  calibration::CheckMechanismKeywords(request.mechanisms, "--mechanisms");  // before any run
  calibration::CalibrationRequest fit = request.calibration;
  fit.forward_model = "reduced";
  fit.realizations = request.realizations;
  fit = CalibrationRequestOf(std::move(fit), request.cache_directory, request.output_directory);
  std::optional<CalibrationCommand> command =
      PrepareCommand(fit, request.output_directory, calibration::DiagnoseOutputNames(), request.progress);
  DiagnoseReport report;
  if (!command) {
    report.wrote_results = false;
    return report;
  }
  const calibration::PreparedCalibration& run = command->run;
  OutputFolder& folder = *command->folder;
  const auto& model = dynamic_cast<const calibration::ReducedChargingModel&>(*run.forward.model);
  report.output_directory = request.output_directory;
  report.simulated = run.forward.simulated;
  report.from_cache = run.forward.from_cache;

  calibration::DiagnosisOptions options;
  options.pairs = request.pairs;
  options.mechanisms = request.mechanisms;
  options.threads = run.inputs.bed.simulation.num_threads;
  options.sigma_trusted = request.sigma_trusted;
  options.keep_all = request.keep_all;
  ProgressBars bars(request.progress);
  bool fitting = false;
  options.progress = [&](int done, int total, const std::string&) {
    if (!fitting) bars.Begin("diagnose: candidate fits", static_cast<double>(total));
    fitting = true;
    bars.Update(static_cast<double>(done));
  };
  const calibration::DiagnosisReport r = calibration::Diagnose(run.inputs.table, model, options);
  if (fitting) bars.End();
  if (!r.packing_warning.empty()) std::cerr << "tribocal: warning: " << r.packing_warning << "\n";
  report.verdict = calibration::VerdictName(r.verdict);
  report.headline = r.headline;
  report.candidates = static_cast<int>(r.candidates.size());
  if (r.chosen >= 0) report.chosen = r.candidates[static_cast<std::size_t>(r.chosen)].name;

  std::optional<calibration::DemCorrection> correction;
  if (request.fidelity && r.chosen >= 0) {
    calibration::DemCorrectionOptions dem;
    dem.cache_directory = run.request.cache_directory;
    dem.build_id = run.request.build_id;
    correction = calibration::CorrectByDem(run.inputs, model, r, options, bars, dem);
    report.fidelity_rms_sigma = correction->after.readings.empty() ? -1.0 : correction->after.rms_sigma;
    report.fidelity_flagged = correction->after.flagged;
    if (report.fidelity_flagged)
      std::cerr << "tribocal: warning: the reduced model differs from the coupled DEM by " << report.fidelity_rms_sigma
                << " sigma RMS at the chosen model's corrected parameters (above "
                << correction->after.threshold_rms_sigma << "): see diagnosis.h5\n";
  }

  WriteResultFiles(folder, calibration::DiagnosisResultFiles(run, r, correction));
  if (request.plot) {
    const auto dir = folder.File("residual_map.png").parent_path();
    PlotResidualMap(dir, r, run.inputs.table, folder.File("residual_map.png"));
    PlotReadings(dir, r, run.inputs.table, folder.File("q_per_m.png"));
    PlotRanking(dir, r, folder.File("ranking.png"));
    PlotParameters(dir, r, folder.File("parameters.png"));
  }
  folder.Commit();
  return report;
}

}  // namespace tribo::app
