// Fitting Delta phi at each relative humidity (DESIGN.md sec. 1, "Fit"): a
// weighted least-squares problem for Ceres Solver over every measurement at
// that humidity (all mass loadings and times), residuals
// (predicted - measured) / sigma. The standard error comes from Ceres'
// covariance of the sigma-weighted problem: the sigmas are taken as the
// measurements' absolute uncertainties, and the reduced chi^2 says whether
// the model explains the readings within them.
#pragma once

#include <limits>
#include <span>
#include <string>
#include <vector>

#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/forward_model.hpp"

namespace tribo::calibration {

struct WorkFunctionFitOptions {
  double initial_eV = 0.5;
  double lower_eV = -20.0;  // bounds of Delta phi in the search
  double upper_eV = 20.0;
};

struct PointResidual {
  int line = 0;                       // the measurement's line in its table
  double mass_loading_g = 0.0;
  double time_s = 0.0;
  double measured_uC_per_kg = 0.0;
  double predicted_uC_per_kg = 0.0;
  double sigma_uC_per_kg = 0.0;
  double normalized() const { return (predicted_uC_per_kg - measured_uC_per_kg) / sigma_uC_per_kg; }
};

struct WorkFunctionFit {
  double rh_percent = 0.0;
  double work_function_difference_eV = 0.0;
  double standard_error_eV = 0.0;
  double chi2 = 0.0;                  // sum of squared normalised residuals
  int num_points = 0;
  // chi^2 per degree of freedom (n - 1); NaN for one reading.
  double reduced_chi2() const {
    return num_points > 1 ? chi2 / (num_points - 1) : std::numeric_limits<double>::quiet_NaN();
  }
  // Ceres converged, and not onto a bound of the search (then the readings
  // ask for a Delta phi beyond +-20 eV: a unit or sign mistake in the table,
  // more likely than physics; the standard error is NaN).
  bool converged = false;
  bool at_bound = false;
  std::vector<PointResidual> residuals;  // in table order
};

// Fits one Delta phi to the measurements (all at one humidity). Throws
// tribo::InputError when they are empty or the model gives no sensitivity
// to Delta phi (every derivative zero).
WorkFunctionFit FitWorkFunction(std::span<const Measurement> measurements, const ForwardModel& model,
                                const WorkFunctionFitOptions& options = {});

// Ceres logs through glog to stderr; this keeps all but fatal messages out
// (the fits say whether they converged). Called by every fit here.
void QuietCeresLog();

// One fit per relative humidity of the table, ascending in RH.
std::vector<WorkFunctionFit> FitWorkFunctionPerHumidity(const ExperimentTable& table, const ForwardModel& model,
                                                        const WorkFunctionFitOptions& options = {});

}  // namespace tribo::calibration
