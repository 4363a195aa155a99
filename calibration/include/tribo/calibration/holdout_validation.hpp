// Validation on held-out mass loadings (DESIGN.md sec. 1, "Validate"): Delta
// phi fitted at each humidity without some mass loadings, and their readings
// predicted, with the error per reading and per (humidity, mass loading).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/forward_model.hpp"

namespace tribo::calibration {

// A held-out mass names a table's mass loading when they agree to 1e-9
// (relative, or absolute below 1 g).
bool SameMassLoading(double a, double b);

// The held-out mass loadings must be some, not all, of the table's at every
// humidity. Throws tribo::ConfigError naming --holdout-mass and `table_path`.
void CheckHoldout(const ExperimentTable& table, const std::vector<double>& holdout_mass_g,
                  const std::string& table_path);

struct HeldOutReading {
  int line = 0;
  double rh_percent = 0.0, mass_loading_g = 0.0, time_s = 0.0;
  double measured_uC_per_kg = 0.0, predicted_uC_per_kg = 0.0, sigma_uC_per_kg = 0.0;
  double error_uC_per_kg = 0.0;          // predicted - measured
  double normalized_error = 0.0;         // error / sigma
};

// The held-out readings of one (humidity, mass loading).
struct HeldOutCondition {
  double rh_percent = 0.0, mass_loading_g = 0.0;
  int num_points = 0;                    // held-out readings
  int fit_points = 0;                    // readings Delta phi was fitted to at this humidity
  double work_function_difference_eV = 0.0, standard_error_eV = 0.0;  // that fit's
  double rms_error_uC_per_kg = 0.0, rms_normalized_error = 0.0, max_abs_normalized_error = 0.0;
};

struct HoldoutValidation {
  std::vector<HeldOutReading> readings;      // by humidity, then table order
  std::vector<HeldOutCondition> conditions;  // by humidity, then mass loading
  int humidities = 0;
  double rms_error_uC_per_kg = 0.0;          // over all held-out readings (NaN for none)
};

// Fits with the model variance (FitWithModelVariance); never changes `model`.
HoldoutValidation ValidateHeldOut(const ExperimentTable& table, const std::vector<double>& holdout_mass_g,
                                  const ForwardModel& model,
                                  const std::map<BedCondition, ChargingResponse>& variance);

}  // namespace tribo::calibration
