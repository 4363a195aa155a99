// Curve forms for Delta phi(RH) (DESIGN.md sec. 2.5), fitted to the
// per-humidity fits (weights 1/standard error^2) and ranked by AICc, with the
// leave-one-humidity-out prediction error of each form. Each fit is a global
// search with NLopt over the shape parameters (controlled random search in
// their bounds, fixed seed; the amplitude is solved for by linear least
// squares at every point) and Ceres Solver from its result and from a few
// fixed starts, the lowest chi^2 kept; Ceres' covariance gives the standard
// errors.
//   linear       Delta phi = a + b RH
//   exponential  Delta phi = phi0 exp(-RH / RH_e)
//   logistic     Delta phi = phi0 / (1 + exp((RH - RH_50) / w))
//   gab          Delta phi = phi0 (1 - theta(x) / theta(1)), x = RH / 100, with
//                the GAB water-adsorption isotherm (monolayers)
//                theta(x) = C K x / ((1 - K x) (1 - K x + C K x)): the
//                work-function difference screened by the adsorbed water,
//                fully at saturation.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "tribo/calibration/work_function_fit.hpp"

namespace tribo::calibration {

enum class CurveForm { kLinear, kExponential, kLogistic, kGab };
inline constexpr CurveForm kAllCurveForms[] = {CurveForm::kLinear, CurveForm::kExponential, CurveForm::kLogistic,
                                               CurveForm::kGab};

std::string CurveFormName(CurveForm form);
// Parameter names with units, in the order of CurveFit::parameters.
std::vector<std::string> CurveParameterNames(CurveForm form);
// Delta phi in eV of `form` with `parameters` at rh_percent.
double EvaluateCurve(CurveForm form, std::span<const double> parameters, double rh_percent);

// One humidity's Delta phi with its standard error: what the curves are fitted to.
struct HumidityPoint {
  double rh_percent = 0.0;
  double work_function_difference_eV = 0.0;
  double standard_error_eV = 0.0;  // > 0
};

struct CurveFit {
  CurveForm form = CurveForm::kLinear;
  std::vector<double> parameters;
  std::vector<double> standard_errors;  // from Ceres' covariance (NaN when it is singular)
  double chi2 = 0.0;
  int num_points = 0;
  // chi^2 + 2k + 2k(k+1)/(n-k-1); only defined when n > k + 1.
  double aicc = 0.0;
  bool aicc_defined = false;
  // Root mean square of (predicted - fitted Delta phi) at each humidity
  // left out of its own fit (eV); defined when n - 1 >= k.
  double leave_one_out_rms_eV = 0.0;
  bool leave_one_out_defined = false;
  bool converged = false;
  bool at_bound = false;  // some parameter ended on its bound (its standard error is then NaN)
  // A selected curve: converged, with an AICc.
  bool selectable() const { return converged && aicc_defined; }
  double Evaluate(double rh_percent) const { return EvaluateCurve(form, parameters, rh_percent); }
};

// NLopt's global search alone: the start it finds for `form` (the closed
// form for the linear one).
std::vector<double> GlobalSearchStart(CurveForm form, std::span<const HumidityPoint> points);
// Ceres from one given start (with covariance); FitHumidityCurve tries several.
CurveFit FitHumidityCurveFrom(CurveForm form, std::span<const HumidityPoint> points, const std::vector<double>& start);

// Fits one form to the points (at least as many points as parameters, else
// tribo::InputError).
CurveFit FitHumidityCurve(CurveForm form, std::span<const HumidityPoint> points);
// Every form the points allow (n >= k): converged fits with an AICc first,
// best AICc first; then converged fits without an AICc and then fits that
// did not converge, each in the order of kAllCurveForms.
std::vector<CurveFit> FitHumidityCurves(std::span<const HumidityPoint> points);

// The converged per-humidity fits with a positive standard error.
std::vector<HumidityPoint> HumidityPoints(std::span<const WorkFunctionFit> fits);

}  // namespace tribo::calibration
