// The diagnosis checked and corrected by the coupled DEM: the DEM at the
// chosen candidate's parameters (the fidelity check), its difference from the
// reduced model held as a correction and the parameters refitted (a defect
// correction, RefitWithCorrection) for a few rounds, and the corrected
// parameters' standard errors from the DEM's own sensitivities.
#pragma once

#include <limits>
#include <string>
#include <vector>

#include "tribo/calibration/calibration_inputs.hpp"
#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/fidelity_check.hpp"
#include "tribo/calibration/progress.hpp"

namespace tribo::calibration {

// Throws tribo::ConfigError when the bed config switches a mechanism on: a
// diagnosis takes the baseline bed (it fits every mechanism itself).
void CheckBaselineBed(const dem::BedConfig& config);

struct DemCorrectionOptions {
  // Refits at most this many times. >= 1.
  int max_rounds = 3;
  // Stops once the DEM is within the fidelity threshold and no parameter
  // moved by more than this many of its standard errors in the last refit.
  double largest_move_standard_errors = 0.5;
  FidelityOptions fidelity;
  // The DEM runs are kept here (and reused); "" keeps none.
  std::string cache_directory;
  std::string build_id;                  // as CalibrationRequest::build_id
  // "" when valid, else the message naming the field, its range and the value.
  std::string Validate() const;
};

struct CorrectionRound {
  int round = 0;
  double rms_sigma = 0.0;                // the DEM against the corrected reduced model
  double reduced_chi2 = 0.0;
  double largest_move_standard_errors = 0.0;  // NaN when nothing was resolved in both fits
};

struct DemCorrection {
  std::string candidate;                 // the chosen candidate's name
  FidelityCheck before;                  // at the chosen candidate's parameters
  FidelityCheck after;                   // at the corrected parameters
  std::vector<CorrectionRound> rounds;
  CandidateFit corrected;                // with errors from the DEM's sensitivities
  // A mechanics candidate only: the RMS difference in sigma that the grid's
  // own trajectory noise predicts (the leave-one-out error, sqrt(1.5) times
  // CandidateFit::grid_scatter_uC_per_kg); it is flagged only beyond twice
  // that as well as beyond the threshold. NaN for a charging candidate.
  double expected_rms_sigma = std::numeric_limits<double>::quiet_NaN();
  // The report's paragraph on the check and the correction (diagnosis.txt).
  std::vector<std::string> lines;
  // When `after` is flagged: the sentence under the headline saying what
  // the verdict then rests on.
  std::string flag;
};

// For report.chosen >= 0. Progress tasks are labelled "diagnose: coupled DEM,
// ...". Throws tribo::ConfigError for invalid options, before any run.
DemCorrection CorrectByDem(const CalibrationInputs& inputs, const ReducedChargingModel& model,
                           const DiagnosisReport& report, const DiagnosisOptions& diagnosis, Progress& progress,
                           const DemCorrectionOptions& options);

}  // namespace tribo::calibration
