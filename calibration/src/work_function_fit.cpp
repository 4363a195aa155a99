// The Ceres fit of Delta phi at one humidity (work_function_fit.hpp).
#include "tribo/calibration/work_function_fit.hpp"

#include <ceres/ceres.h>
#include <glog/logging.h>

#include <cmath>
#include <sstream>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

// (model(Delta phi) - measured) / sigma for one measurement, with the
// model's own derivative.
class MeasurementResidual final : public ceres::SizedCostFunction<1, 1> {
 public:
  MeasurementResidual(const ForwardModel& model, const Measurement& m) : model_(model), m_(m) {}
  bool Evaluate(double const* const* parameters, double* residual, double** jacobians) const override {
    const Prediction p = model_.Predict(parameters[0][0], m_);
    residual[0] = (p.q_per_m_uC_per_kg - m_.q_per_m_uC_per_kg) / m_.sigma_uC_per_kg;
    if (jacobians != nullptr && jacobians[0] != nullptr)
      jacobians[0][0] = p.derivative_uC_per_kg_per_eV / m_.sigma_uC_per_kg;
    return std::isfinite(residual[0]);
  }

 private:
  const ForwardModel& model_;
  const Measurement& m_;
};

}  // namespace

void QuietCeresLog() {
  // Ceres reports through glog, which writes to stderr before (and without)
  // InitGoogleLogging: a search step that leaves a curve's domain would print
  // a line there. The fits report their own outcome (converged, chi^2).
  FLAGS_minloglevel = google::GLOG_FATAL;
}

WorkFunctionFit FitWorkFunction(std::span<const Measurement> measurements, const ForwardModel& model,
                                const WorkFunctionFitOptions& options) {
  if (measurements.empty()) throw InputError("FitWorkFunction: no measurements");
  WorkFunctionFit fit;
  fit.rh_percent = measurements.front().rh_percent;
  fit.num_points = static_cast<int>(measurements.size());
  double sensitivity = 0.0;
  for (const auto& m : measurements) sensitivity += std::abs(model.Predict(options.initial_eV, m).derivative_uC_per_kg_per_eV);
  if (!(sensitivity > 0.0)) {
    std::ostringstream out;
    out << "rh_percent " << fit.rh_percent << " (line " << measurements.front().line
        << " on): the forward model predicts the same q/m for every Delta phi at these conditions, so Delta phi "
           "cannot be fitted (are all times 0?)";
    throw InputError(out.str());
  }

  QuietCeresLog();
  double phi = options.initial_eV;
  ceres::Problem problem;
  for (const auto& m : measurements) problem.AddResidualBlock(new MeasurementResidual(model, m), nullptr, &phi);
  problem.SetParameterLowerBound(&phi, 0, options.lower_eV);
  problem.SetParameterUpperBound(&phi, 0, options.upper_eV);
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::DENSE_QR;
  solver.max_num_iterations = 100;
  solver.function_tolerance = 1e-12;
  solver.parameter_tolerance = 1e-12;
  solver.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &problem, &summary);
  fit.work_function_difference_eV = phi;
  fit.chi2 = summary.final_cost >= 0.0 ? 2.0 * summary.final_cost : HUGE_VAL;  // Ceres' cost: half the sum of squares
  const double margin = 1e-9 * (options.upper_eV - options.lower_eV);
  fit.at_bound = phi - options.lower_eV <= margin || options.upper_eV - phi <= margin;
  fit.converged = summary.IsSolutionUsable() && summary.termination_type == ceres::CONVERGENCE && !fit.at_bound;

  ceres::Covariance::Options covariance_options;
  ceres::Covariance covariance(covariance_options);
  std::vector<std::pair<const double*, const double*>> blocks = {{&phi, &phi}};
  double variance = NAN;
  if (!fit.at_bound && covariance.Compute(blocks, &problem)) covariance.GetCovarianceBlock(&phi, &phi, &variance);
  fit.standard_error_eV = std::sqrt(variance);  // NaN at a bound: the covariance ignores it

  for (const auto& m : measurements) {
    const Prediction p = model.Predict(phi, m);
    fit.residuals.push_back({m.line, m.mass_loading_g, m.time_s, m.q_per_m_uC_per_kg, p.q_per_m_uC_per_kg,
                             m.sigma_uC_per_kg});
  }
  return fit;
}

std::vector<WorkFunctionFit> FitWorkFunctionPerHumidity(const ExperimentTable& table, const ForwardModel& model,
                                                        const WorkFunctionFitOptions& options) {
  std::vector<WorkFunctionFit> fits;
  for (const double rh : table.RelativeHumidities()) {
    const auto rows = table.AtHumidity(rh);
    fits.push_back(FitWorkFunction(rows, model, options));
  }
  return fits;
}

}  // namespace tribo::calibration
