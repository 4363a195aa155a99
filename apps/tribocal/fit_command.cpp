// `tribocal fit` and `tribocal validate`: the request made from the options,
// then the calibration library (the forward runs, the fit and curve choice or
// the held-out validation, the fidelity check) and its result files, staged in
// the output folder with the plots.
#include "fit_command.hpp"

#include <iostream>

#include "calibration_command.hpp"
#include "plots.hpp"
#include "progress.hpp"
#include "tribo/calibration/fidelity_check.hpp"
#include "tribo/calibration/fit_delta_phi.hpp"
#include "tribo/calibration/holdout_validation.hpp"
#include "tribo/calibration/text.hpp"

namespace tribo::app {

namespace {

calibration::CalibrationRequest LibraryRequest(const FitRequest& r) {
  return CalibrationRequestOf(r.calibration, r.cache_directory, r.output_directory);
}

FitReport ReportOf(const FitRequest& request, const calibration::PreparedCalibration& run) {
  FitReport report;
  report.output_directory = request.output_directory;
  report.measurements = static_cast<int>(run.inputs.table.rows.size());
  report.simulated = run.forward.simulated;
  report.from_cache = run.forward.from_cache;
  report.ranks = run.mpi_ranks;
  return report;
}

FitReport NotRoot() {
  FitReport report;
  report.wrote_results = false;
  return report;
}

}  // namespace

FitReport RunFit(const FitRequest& request) {
  std::optional<CalibrationCommand> command = PrepareCommand(LibraryRequest(request), request.output_directory,
                                                             calibration::FitOutputNames(), request.progress);
  if (!command) return NotRoot();
  const calibration::PreparedCalibration& run = command->run;
  OutputFolder& folder = *command->folder;
  FitReport report = ReportOf(request, run);

  const calibration::DeltaPhiFit fit =
      calibration::FitDeltaPhi(run.inputs.table, *run.forward.model, run.forward.variance);
  for (const auto& warning : fit.warnings) std::cerr << "tribocal: warning: " << warning << "\n";
  std::optional<calibration::FidelityCheck> fidelity;
  if (request.fidelity) {
    ProgressBars bars(request.progress);
    fidelity = calibration::CheckFitFidelity(run.inputs, fit.fits, *run.forward.model, request.calibration.realizations, bars);
    report.fidelity_rms_sigma = fidelity->rms_sigma;
    report.fidelity_flagged = fidelity->flagged;
    if (fidelity->flagged)
      std::cerr << "tribocal: warning: the forward model differs from the coupled DEM by "
                << calibration::RoundTripText(fidelity->rms_sigma) << " sigma RMS at the fitted Delta phi (above "
                << calibration::RoundTripText(fidelity->threshold_rms_sigma) << "): see fidelity.csv\n";
  }
  report.humidities = static_cast<int>(fit.fits.size());
  report.curves = static_cast<int>(fit.curves.size());
  if (fit.choice) {
    report.selected_curve = calibration::CurveFormName(fit.choice->curve.form);
    report.choice_criterion = fit.choice->criterion;
    report.no_form_passes = fit.choice->no_form_passes;
  }

  WriteResultFiles(folder, calibration::FitResultFiles(run, fit, fidelity));
  const auto png = folder.File("fit.png"), curves_png = folder.File("q_per_m.png");
  if (request.plot) {
    const auto rhs = run.inputs.table.RelativeHumidities();
    PlotFit(png.parent_path(), fit.curves, fit.choice, rhs.front(), rhs.back(), png);
    PlotCurves(png.parent_path(), run.inputs.table, curves_png);
  }
  folder.Commit();
  return report;
}

FitReport RunValidate(const FitRequest& request) {
  std::optional<CalibrationCommand> command =
      PrepareCommand(LibraryRequest(request), request.output_directory, calibration::ValidateOutputNames(),
                     request.progress, [&](const calibration::CalibrationInputs& in) {
                       calibration::CheckHoldout(in.table, request.holdout_mass_g, request.calibration.table_path);
                     });
  if (!command) return NotRoot();
  const calibration::PreparedCalibration& run = command->run;
  OutputFolder& folder = *command->folder;
  FitReport report = ReportOf(request, run);

  const calibration::HoldoutValidation validation = calibration::ValidateHeldOut(
      run.inputs.table, request.holdout_mass_g, *run.forward.model, run.forward.variance);
  report.humidities = validation.humidities;
  report.validation_rms_uC_per_kg = validation.rms_error_uC_per_kg;

  WriteResultFiles(folder, calibration::ValidationResultFiles(run, request.holdout_mass_g, validation));
  const auto png = folder.File("validation.png");
  if (request.plot) PlotValidation(png);
  folder.Commit();
  return report;
}

}  // namespace tribo::app
