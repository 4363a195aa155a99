// Curve forms for Delta phi(RH) (DESIGN.md sec. 2.5), fitted to the
// per-humidity fits (weights 1/standard error^2) and ranked by AICc (the
// choice of the curve to use is ChooseCurve's, below), with the
// leave-one-humidity-out prediction error of each form and its goodness of
// fit (chi^2 against the per-humidity standard errors and its p-value). Each
// fit is a global search with NLopt over the shape parameters (controlled
// random search in their bounds, fixed seed; the amplitudes are solved for by
// linear least squares at every point) and Ceres Solver from its result and
// from a few fixed starts, the lowest chi^2 kept; Ceres' covariance gives the
// standard errors.
//   linear       Delta phi = a + b RH
//   exponential  Delta phi = phi0 exp(-RH / RH_e)
//   logistic     Delta phi = phi0 / (1 + exp((RH - RH_50) / w))
//   gab          Delta phi = phi0 (1 - theta(x) / theta(1)), x = RH / 100, with
//                the GAB water-adsorption isotherm (monolayers)
//                theta(x) = C K x / ((1 - K x) (1 - K x + C K x)): the
//                work-function difference screened by the adsorbed water,
//                fully at saturation.
//   logistic4    Delta phi = phi_wet + (phi_dry - phi_wet) / (1 + exp((RH - RH_50) / w)):
//                a dry plateau and a wet limit that need not be zero.
//   gab_offset   Delta phi = phi_wet + (phi0 - phi_wet) (1 - theta(x) / theta(1)):
//                the isotherm's screening, incomplete at saturation.
// and, for when no closed form fits, the monotone curve: the per-humidity
// values made monotone by weighted isotonic regression (pool adjacent
// violators) and joined by a monotone cubic (Fritsch-Carlson), constant
// beyond the end humidities (MonotoneCurve).
#pragma once

#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "tribo/calibration/work_function_fit.hpp"

namespace tribo::calibration {

enum class CurveForm { kLinear, kExponential, kLogistic, kGab, kLogistic4, kGabOffset, kMonotone };
// The closed forms, each fitted by FitHumidityCurves.
inline constexpr CurveForm kAllCurveForms[] = {CurveForm::kLinear,   CurveForm::kExponential, CurveForm::kLogistic,
                                               CurveForm::kGab,      CurveForm::kLogistic4,   CurveForm::kGabOffset};

std::string CurveFormName(CurveForm form);
// The form of a name ("logistic4"); false when there is none.
bool CurveFormOf(const std::string& name, CurveForm& form);
// Parameter names with units, in the order of CurveFit::parameters (for the
// monotone curve: rh_<k>_percent then delta_phi_<k>_eV for each knot k).
std::vector<std::string> CurveParameterNames(CurveForm form, std::size_t knots = 0);
// Delta phi in eV of `form` with `parameters` at rh_percent.
double EvaluateCurve(CurveForm form, std::span<const double> parameters, double rh_percent);
// The gradient of EvaluateCurve over the parameters (automatic
// differentiation for the closed forms, central differences over the
// monotone curve's values; zero over its knot humidities, which are not
// fitted).
std::vector<double> CurveGradient(CurveForm form, std::span<const double> parameters, double rh_percent);
// The 1-sigma uncertainty of the curve at rh_percent from the parameters'
// covariance (row-major, k x k) by the delta method, sqrt(g' C g) with g
// the gradient; NaN when the covariance holds a NaN where g is not zero.
double CurveSigma(CurveForm form, std::span<const double> parameters, std::span<const double> covariance,
                  double rh_percent);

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
  // The parameters' covariance, row-major k x k (NaN rows and columns for a
  // parameter on its bound; all NaN when singular).
  std::vector<double> covariance;
  double chi2 = 0.0;
  int num_points = 0;
  int num_parameters = 0;
  // The goodness of fit: P(chi^2 >= this chi^2) for num_points -
  // num_parameters degrees of freedom (NaN without a degree of freedom). A
  // form with p < 0.01 does not describe the per-humidity values.
  double p_value = 0.0;
  double reduced_chi2() const {
    return num_points > num_parameters ? chi2 / (num_points - num_parameters) : std::numeric_limits<double>::quiet_NaN();
  }
  // chi^2 + 2k + 2k(k+1)/(n-k-1); only defined when n > k + 1.
  double aicc = 0.0;
  bool aicc_defined = false;
  // chi^2 + k ln n: defined whenever chi^2 is (n >= k), so that forms can be
  // compared at humidities too few for an AICc (ChooseCurve).
  double bic = 0.0;
  // Root mean square of (predicted - fitted Delta phi) at each humidity
  // left out of its own fit (eV); defined when n - 1 >= k.
  double leave_one_out_rms_eV = 0.0;
  bool leave_one_out_defined = false;
  bool converged = false;
  bool at_bound = false;  // some parameter ended on its bound (its standard error is then NaN)
  // Ranked by AICc: converged, with an AICc (FitHumidityCurves' first tier).
  bool selectable() const { return converged && aicc_defined; }
  // Passes its goodness-of-fit test: converged, with a degree of freedom
  // for the test and p >= 0.01 (what ChooseCurve chooses among).
  bool passes() const { return converged && p_value >= 0.01; }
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

// The monotone curve through the points (at least 2): see the header's
// first lines. Its parameters are the knots (the points' humidities, then
// their isotonic values, one value per point; pooled points share one); the
// covariance of the values is that of the pooled weighted means. Not ranked
// by AICc (selectable() is false); its chi^2 and p-value are against the
// points like the forms'.
CurveFit MonotoneCurve(std::span<const HumidityPoint> points);

// The curve a researcher should use: among the forms that pass their
// goodness-of-fit test (passes()), the one with the fewest parameters, and
// among those with as many the lowest BIC. Both exist at any number of
// humidities a form can be tested at, where the AICc needs n > k + 1 (with 5
// humidities a 4-parameter form has none). When forms were tested and none
// passes, the monotone curve. `fits` as FitHumidityCurves returns them;
// nullopt when no form could be tested (no converged form with a degree of
// freedom, e.g. 2 humidities) or there are fewer than 2 points.
inline constexpr const char* kFormChoiceCriterion = "fewest parameters that pass (p >= 0.01), then lowest BIC";
inline constexpr const char* kMonotoneChoiceCriterion = "no form passes (p >= 0.01): the monotone curve";
struct CurveChoice {
  CurveFit curve;
  bool no_form_passes = false;  // every tested form has p < 0.01: the curve is the monotone one
  std::string criterion;        // what chose it: kFormChoiceCriterion or kMonotoneChoiceCriterion
  std::string reason;           // a sentence, for the output
};
std::optional<CurveChoice> ChooseCurve(std::span<const CurveFit> fits, std::span<const HumidityPoint> points);

// The converged per-humidity fits with a positive standard error.
std::vector<HumidityPoint> HumidityPoints(std::span<const WorkFunctionFit> fits);

}  // namespace tribo::calibration
