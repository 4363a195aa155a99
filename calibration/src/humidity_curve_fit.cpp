#include "tribo/calibration/humidity_curve_fit.hpp"

#include <ceres/ceres.h>
#include <glog/logging.h>
#include <nlopt.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

template <typename T>
T CurveValue(CurveForm form, const T* p, double rh_percent) {
  using std::exp;
  switch (form) {
    case CurveForm::kLinear:
      return p[0] + p[1] * rh_percent;
    case CurveForm::kExponential:
      return p[0] * exp(-rh_percent / p[1]);
    case CurveForm::kLogistic:
      return p[0] / (1.0 + exp((rh_percent - p[1]) / p[2]));
    case CurveForm::kGab: {
      auto theta = [&](double x) {
        const T kx = p[2] * x;
        return p[1] * kx / ((1.0 - kx) * (1.0 - kx + p[1] * kx));
      };
      return p[0] * (1.0 - theta(rh_percent / 100.0) / theta(1.0));
    }
  }
  return T(kNaN);
}

int NumParameters(CurveForm form) {
  switch (form) {
    case CurveForm::kLinear:
    case CurveForm::kExponential:
      return 2;
    case CurveForm::kLogistic:
    case CurveForm::kGab:
      return 3;
  }
  return 0;
}

template <int K>
struct PointResidualFunctor {
  CurveForm form;
  HumidityPoint point;
  template <typename T>
  bool operator()(const T* p, T* r) const {
    r[0] = (CurveValue(form, p, point.rh_percent) - point.work_function_difference_eV) / point.standard_error_eV;
    return true;
  }
};

struct Bounds {
  std::vector<double> lower, upper;
};

Bounds ParameterBounds(CurveForm form) {
  const double inf = std::numeric_limits<double>::infinity();
  switch (form) {
    case CurveForm::kLinear:
      return {{-inf, -inf}, {inf, inf}};
    case CurveForm::kExponential:
      return {{-inf, 1.0}, {inf, 1.0e4}};  // RH_e in %
    case CurveForm::kLogistic:
      return {{-inf, -50.0, 0.5}, {inf, 150.0, 100.0}};  // RH_50, w in %
    case CurveForm::kGab:
      return {{-inf, 0.01, 0.01}, {inf, 1000.0, 0.99}};  // C, K
  }
  return {};
}

// Starting points: a few spread over the ranges that data between 0 and 100 % RH can tell apart.
std::vector<std::vector<double>> StartingPoints(CurveForm form, std::span<const HumidityPoint> points) {
  double phi_max = 0.0;
  for (const auto& p : points)
    if (std::abs(p.work_function_difference_eV) > std::abs(phi_max)) phi_max = p.work_function_difference_eV;
  switch (form) {
    case CurveForm::kLinear:
      return {{phi_max, 0.0}};
    case CurveForm::kExponential:
      return {{phi_max, 20.0}, {phi_max, 60.0}, {phi_max, 200.0}};
    case CurveForm::kLogistic:
      return {{phi_max, 30.0, 10.0}, {phi_max, 50.0, 10.0}, {phi_max, 70.0, 10.0}, {phi_max, 50.0, 30.0}};
    case CurveForm::kGab:
      return {{phi_max, 10.0, 0.7}, {phi_max, 1.0, 0.9}, {phi_max, 100.0, 0.5}, {phi_max, 10.0, 0.95}};
  }
  return {};
}

double Chi2(CurveForm form, std::span<const HumidityPoint> points, const double* p) {
  double chi2 = 0.0;
  for (const auto& point : points) {
    const double r = (CurveValue(form, p, point.rh_percent) - point.work_function_difference_eV) / point.standard_error_eV;
    chi2 += r * r;
  }
  return std::isfinite(chi2) ? chi2 : HUGE_VAL;
}

template <int K>
CurveFit Solve(CurveForm form, std::span<const HumidityPoint> points, const std::vector<double>& start,
               bool with_covariance) {
  CurveFit fit;
  fit.form = form;
  fit.num_points = static_cast<int>(points.size());
  std::array<double, K> p{};
  std::copy(start.begin(), start.end(), p.begin());
  ceres::Problem problem;
  for (const auto& point : points)
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<PointResidualFunctor<K>, 1, K>(new PointResidualFunctor<K>{form, point}),
        nullptr, p.data());
  const Bounds b = ParameterBounds(form);
  for (int k = 0; k < K; ++k) {
    if (std::isfinite(b.lower[k])) problem.SetParameterLowerBound(p.data(), k, b.lower[k]);
    if (std::isfinite(b.upper[k])) problem.SetParameterUpperBound(p.data(), k, b.upper[k]);
  }
  QuietCeresLog();
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 200;
  options.function_tolerance = 1e-14;
  options.parameter_tolerance = 1e-12;
  options.gradient_tolerance = 1e-14;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  fit.converged = summary.IsSolutionUsable() && summary.termination_type == ceres::CONVERGENCE;
  // A first evaluation that failed leaves final_cost at -1: no chi^2 then.
  fit.chi2 = summary.IsSolutionUsable() && summary.final_cost >= 0.0 ? 2.0 * summary.final_cost : HUGE_VAL;
  fit.parameters.assign(p.begin(), p.end());
  fit.standard_errors.assign(K, kNaN);
  std::array<bool, K> on_bound{};
  for (int k = 0; k < K; ++k) {
    const double scale = 1e-9 * std::max(1.0, std::abs(p[k]));
    on_bound[k] = (std::isfinite(b.lower[k]) && p[k] - b.lower[k] <= scale) ||
                  (std::isfinite(b.upper[k]) && b.upper[k] - p[k] <= scale);
    fit.at_bound = fit.at_bound || on_bound[k];
  }
  if (with_covariance && fit.converged) {
    // The default options refuse a rank-deficient problem (a parameter the
    // points cannot fix): its standard errors then stay NaN, rather than the
    // pseudo-inverse's small, meaningless values.
    ceres::Covariance::Options covariance_options;
    covariance_options.algorithm_type = ceres::DENSE_SVD;
    ceres::Covariance covariance(covariance_options);
    std::vector<std::pair<const double*, const double*>> blocks = {{p.data(), p.data()}};
    std::array<double, K * K> c{};
    if (covariance.Compute(blocks, &problem) && covariance.GetCovarianceBlock(p.data(), p.data(), c.data()))
      for (int k = 0; k < K; ++k)
        // At a bound the covariance of the unbounded problem says nothing.
        fit.standard_errors[k] = c[k * K + k] > 0.0 && !on_bound[k] ? std::sqrt(c[k * K + k]) : kNaN;
  }
  return fit;
}

CurveFit SolveFrom(CurveForm form, std::span<const HumidityPoint> points, const std::vector<double>& start,
                   bool with_covariance) {
  return NumParameters(form) == 2 ? Solve<2>(form, points, start, with_covariance)
                                  : Solve<3>(form, points, start, with_covariance);
}

CurveFit FitFrom(CurveForm form, std::span<const HumidityPoint> points, bool with_covariance) {
  CurveFit best;
  bool have = false;
  std::vector<std::vector<double>> starts = StartingPoints(form, points);
  starts.insert(starts.begin(), GlobalSearchStart(form, points));
  for (const auto& start : starts) {
    CurveFit fit = NumParameters(form) == 2 ? Solve<2>(form, points, start, false) : Solve<3>(form, points, start, false);
    if (!have || (fit.converged && (!best.converged || fit.chi2 < best.chi2))) {
      best = fit;
      have = true;
    }
  }
  if (with_covariance) best = SolveFrom(form, points, best.parameters, true);  // its covariance
  return best;
}

}  // namespace

namespace {
// Every form is phi0 (or a) times a shape plus, for the linear form, a slope:
// for given shape parameters the best amplitude is a weighted linear least
// squares, so the global search runs over the shape parameters alone
// (variable projection) and no box is needed for the amplitude.
struct Projected {
  double amplitude = 0.0;
  double chi2 = HUGE_VAL;
};

Projected ProjectAmplitude(CurveForm form, std::span<const HumidityPoint> points, std::vector<double> p) {
  p[0] = 1.0;
  double gg = 0.0, gf = 0.0;
  for (const auto& q : points) {
    const double w = 1.0 / (q.standard_error_eV * q.standard_error_eV);
    const double g = CurveValue(form, p.data(), q.rh_percent);
    gg += w * g * g;
    gf += w * g * q.work_function_difference_eV;
  }
  Projected out;
  if (!(gg > 0.0) || !std::isfinite(gg)) return out;
  p[0] = gf / gg;
  out.amplitude = p[0];
  out.chi2 = Chi2(form, points, p.data());
  return out;
}

// Closed-form weighted least squares of a + b RH.
std::vector<double> LinearLeastSquares(std::span<const HumidityPoint> points) {
  double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const auto& q : points) {
    const double w = 1.0 / (q.standard_error_eV * q.standard_error_eV);
    sw += w;
    sx += w * q.rh_percent;
    sy += w * q.work_function_difference_eV;
    sxx += w * q.rh_percent * q.rh_percent;
    sxy += w * q.rh_percent * q.work_function_difference_eV;
  }
  const double det = sw * sxx - sx * sx;
  if (!(std::abs(det) > 0.0)) return {sy / sw, 0.0};
  return {(sxx * sy - sx * sxy) / det, (sw * sxy - sx * sy) / det};
}
}  // namespace

std::vector<double> GlobalSearchStart(CurveForm form, std::span<const HumidityPoint> points) {
  if (form == CurveForm::kLinear) return LinearLeastSquares(points);
  const int k = NumParameters(form);
  const Bounds bounds = ParameterBounds(form);
  // The shape parameters, those that span decades (RH_e, the logistic
  // width, GAB's C) in their logarithm, so that the search spends its
  // samples evenly over the decades.
  std::vector<bool> logarithmic(static_cast<std::size_t>(k), false);
  if (form == CurveForm::kExponential) logarithmic[1] = true;
  if (form == CurveForm::kLogistic) logarithmic[2] = true;
  if (form == CurveForm::kGab) logarithmic[1] = true;
  std::vector<double> lower, upper;
  for (int j = 1; j < k; ++j) {
    const auto u = static_cast<std::size_t>(j);
    lower.push_back(logarithmic[u] ? std::log(bounds.lower[u]) : bounds.lower[u]);
    upper.push_back(logarithmic[u] ? std::log(bounds.upper[u]) : bounds.upper[u]);
  }
  struct Objective {
    CurveForm form;
    std::span<const HumidityPoint> points;
    const std::vector<bool>* logarithmic;
    std::vector<double> Parameters(const std::vector<double>& y) const {
      std::vector<double> p(y.size() + 1, 1.0);
      for (std::size_t j = 0; j < y.size(); ++j) p[j + 1] = (*logarithmic)[j + 1] ? std::exp(y[j]) : y[j];
      return p;
    }
  } objective{form, points, &logarithmic};
  // Controlled random search with local mutation: derivative-free, bounded,
  // and with a fixed seed the same start every time.
  nlopt::srand(20261218);
  nlopt::opt opt(nlopt::GN_CRS2_LM, static_cast<unsigned>(k - 1));
  opt.set_lower_bounds(lower);
  opt.set_upper_bounds(upper);
  opt.set_min_objective(
      [](const std::vector<double>& y, std::vector<double>& /*grad*/, void* data) {
        const auto* o = static_cast<const Objective*>(data);
        return ProjectAmplitude(o->form, o->points, o->Parameters(y)).chi2;
      },
      &objective);
  opt.set_maxeval(1000 * (k - 1));
  std::vector<double> y(lower.size());
  for (std::size_t j = 0; j < y.size(); ++j) y[j] = 0.5 * (lower[j] + upper[j]);
  double chi2 = 0.0;
  try {
    opt.optimize(y, chi2);
  } catch (const std::exception&) {
    // NLopt stops on round-off or its own limits; y is then its best point so far.
  }
  std::vector<double> p = objective.Parameters(y);
  p[0] = ProjectAmplitude(form, points, p).amplitude;
  return p;
}

CurveFit FitHumidityCurveFrom(CurveForm form, std::span<const HumidityPoint> points, const std::vector<double>& start) {
  if (static_cast<int>(start.size()) != NumParameters(form))
    throw InputError("the " + CurveFormName(form) + " curve has " + std::to_string(NumParameters(form)) +
                     " parameters; the start has " + std::to_string(start.size()));
  return SolveFrom(form, points, start, true);
}

std::string CurveFormName(CurveForm form) {
  switch (form) {
    case CurveForm::kLinear: return "linear";
    case CurveForm::kExponential: return "exponential";
    case CurveForm::kLogistic: return "logistic";
    case CurveForm::kGab: return "gab";
  }
  return "?";
}

std::vector<std::string> CurveParameterNames(CurveForm form) {
  switch (form) {
    case CurveForm::kLinear: return {"a_eV", "b_eV_per_percent"};
    case CurveForm::kExponential: return {"phi0_eV", "rh_e_percent"};
    case CurveForm::kLogistic: return {"phi0_eV", "rh_50_percent", "width_percent"};
    case CurveForm::kGab: return {"phi0_eV", "gab_c", "gab_k"};
  }
  return {};
}

double EvaluateCurve(CurveForm form, std::span<const double> parameters, double rh_percent) {
  if (static_cast<int>(parameters.size()) != NumParameters(form)) return kNaN;
  return CurveValue(form, parameters.data(), rh_percent);
}

CurveFit FitHumidityCurve(CurveForm form, std::span<const HumidityPoint> points) {
  const int k = NumParameters(form);
  const int n = static_cast<int>(points.size());
  if (n < k)
    throw InputError("the " + CurveFormName(form) + " curve has " + std::to_string(k) + " parameters, but only " +
                     std::to_string(n) + " humidities were fitted");
  for (const auto& p : points)
    if (!(p.standard_error_eV > 0.0) || !std::isfinite(p.work_function_difference_eV))
      throw InputError("rh_percent " + std::to_string(p.rh_percent) +
                       ": Delta phi has no positive, finite standard error; the curves cannot weight it");
  CurveFit fit = FitFrom(form, points, true);
  if (n > k + 1) {
    fit.aicc = fit.chi2 + 2.0 * k + 2.0 * k * (k + 1.0) / (n - k - 1.0);
    fit.aicc_defined = true;
  }
  if (n - 1 >= k) {
    double sum2 = 0.0;
    for (int leave = 0; leave < n; ++leave) {
      std::vector<HumidityPoint> rest;
      for (int i = 0; i < n; ++i)
        if (i != leave) rest.push_back(points[static_cast<std::size_t>(i)]);
      const CurveFit partial = FitFrom(form, rest, false);
      const auto& left = points[static_cast<std::size_t>(leave)];
      const double e = partial.Evaluate(left.rh_percent) - left.work_function_difference_eV;
      sum2 += e * e;
    }
    fit.leave_one_out_rms_eV = std::sqrt(sum2 / n);
    fit.leave_one_out_defined = true;
  }
  return fit;
}

std::vector<CurveFit> FitHumidityCurves(std::span<const HumidityPoint> points) {
  std::vector<CurveFit> fits;
  for (const CurveForm form : kAllCurveForms)
    if (static_cast<int>(points.size()) >= NumParameters(form)) fits.push_back(FitHumidityCurve(form, points));
  // Converged fits with an AICc first, by AICc; then converged ones without;
  // fits that did not converge last.
  auto tier = [](const CurveFit& c) { return !c.converged ? 2 : c.aicc_defined ? 0 : 1; };
  std::stable_sort(fits.begin(), fits.end(), [&](const CurveFit& a, const CurveFit& b) {
    if (tier(a) != tier(b)) return tier(a) < tier(b);
    return tier(a) == 0 && a.aicc < b.aicc;
  });
  return fits;
}

std::vector<HumidityPoint> HumidityPoints(std::span<const WorkFunctionFit> fits) {
  std::vector<HumidityPoint> points;
  for (const auto& f : fits)
    if (f.converged && f.standard_error_eV > 0.0)
      points.push_back({f.rh_percent, f.work_function_difference_eV, f.standard_error_eV});
  return points;
}

}  // namespace tribo::calibration
