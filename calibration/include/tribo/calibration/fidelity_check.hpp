// The fidelity check of a forward model: the coupled DEM run at the fitted
// parameters against the forward model's prediction at every reading, in
// units of the reading's sigma. `fit --fidelity` checks the fit's forward
// model with it, `diagnose` the reduced model at the chosen candidate's
// parameters (dem_correction.hpp).
#pragma once

#include <limits>
#include <string>
#include <vector>

#include "tribo/calibration/calibration_inputs.hpp"
#include "tribo/calibration/forward_model.hpp"
#include "tribo/calibration/progress.hpp"
#include "tribo/calibration/work_function_fit.hpp"

namespace tribo::calibration {

struct FidelityOptions {
  // The check flags a forward model whose RMS difference from the DEM is
  // above this many sigma. > 0.
  double threshold_rms_sigma = 0.5;
  // "" when valid, else the message naming the field, its range and the value.
  std::string Validate() const;
};

struct FidelityReading {
  double rh_percent = 0.0, mass_loading_g = 0.0, time_s = 0.0;
  double model_uC_per_kg = 0.0;          // the forward model's prediction
  double dem_uC_per_kg = 0.0;            // the coupled DEM's q/m there
  double sigma_uC_per_kg = 0.0;
  double difference_sigma = 0.0;         // (model - DEM) / sigma
};

struct FidelityCheck {
  std::vector<FidelityReading> readings;
  double rms_sigma = std::numeric_limits<double>::quiet_NaN();  // NaN for no reading
  double max_abs_sigma = 0.0;
  bool flagged = false;                  // rms_sigma > threshold_rms_sigma
  double threshold_rms_sigma = 0.5;
};

// The check of readings whose model and DEM values are given: fills in each
// difference_sigma, their RMS and largest magnitude, and the flag. Throws
// tribo::ConfigError for invalid options (as CheckFitFidelity does).
FidelityCheck CompareWithDem(std::vector<FidelityReading> readings, const FidelityOptions& options = {});

// fit --fidelity: the coupled DEM at the fitted Delta phi of every converged
// humidity, for each of its bed conditions (the mean over `realizations`
// packings), against `model` at every reading there. Progress tasks are
// labelled "fidelity: RH ...".
FidelityCheck CheckFitFidelity(const CalibrationInputs& inputs, const std::vector<WorkFunctionFit>& fits,
                               const ForwardModel& model, int realizations, Progress& progress,
                               const FidelityOptions& options = {});

}  // namespace tribo::calibration
