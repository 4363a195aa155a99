// The Delta phi(RH) curve forms, their global fits, ranking and choice
// (humidity_curve_fit.hpp).
#include "tribo/calibration/humidity_curve_fit.hpp"

#include <ceres/ceres.h>
#include <glog/logging.h>
#include <nlopt.hpp>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cmath>
#include <limits>

#include "tribo/calibration/statistics.hpp"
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
    case CurveForm::kGab:
    case CurveForm::kGabOffset: {
      auto theta = [&](double x) {
        const T kx = p[2] * x;
        return p[1] * kx / ((1.0 - kx) * (1.0 - kx + p[1] * kx));
      };
      const T screened = 1.0 - theta(rh_percent / 100.0) / theta(1.0);
      if (form == CurveForm::kGab) return p[0] * screened;
      return p[3] + (p[0] - p[3]) * screened;
    }
    case CurveForm::kLogistic4:
      return p[3] + (p[0] - p[3]) / (1.0 + exp((rh_percent - p[1]) / p[2]));
    case CurveForm::kMonotone:
      break;  // not a closed form: MonotoneValue
  }
  return T(kNaN);
}

// The monotone cubic through knots (x ascending, y) with the shape-keeping
// slopes of Fritsch and Carlson (weighted harmonic means of the secants
// inside, zero at a local extremum; one-sided ends limited as in Fritsch
// and Butland), constant beyond the ends.
double MonotoneValue(std::span<const double> x, std::span<const double> y, double at) {
  const std::size_t n = x.size();
  if (n == 0) return kNaN;
  if (n == 1 || at <= x[0]) return y[0];
  if (at >= x[n - 1]) return y[n - 1];
  std::vector<double> h(n - 1), delta(n - 1), d(n, 0.0);
  for (std::size_t k = 0; k + 1 < n; ++k) {
    h[k] = x[k + 1] - x[k];
    delta[k] = (y[k + 1] - y[k]) / h[k];
  }
  if (n == 2) {
    d[0] = d[1] = delta[0];
  } else {
    for (std::size_t k = 1; k + 1 < n; ++k) {
      if (delta[k - 1] * delta[k] <= 0.0) continue;
      const double w1 = 2.0 * h[k] + h[k - 1], w2 = h[k] + 2.0 * h[k - 1];
      d[k] = (w1 + w2) / (w1 / delta[k - 1] + w2 / delta[k]);
    }
    auto end_slope = [](double h0, double h1, double d0, double d1) {
      double e = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
      if (e * d0 <= 0.0) e = 0.0;
      else if (d0 * d1 <= 0.0 && std::abs(e) > 3.0 * std::abs(d0)) e = 3.0 * d0;
      return e;
    };
    d[0] = end_slope(h[0], h[1], delta[0], delta[1]);
    d[n - 1] = end_slope(h[n - 2], h[n - 3], delta[n - 2], delta[n - 3]);
  }
  std::size_t k = 0;
  while (k + 2 < n && at > x[k + 1]) ++k;
  const double t = (at - x[k]) / h[k], t2 = t * t, t3 = t2 * t;
  return (2.0 * t3 - 3.0 * t2 + 1.0) * y[k] + (t3 - 2.0 * t2 + t) * h[k] * d[k] + (-2.0 * t3 + 3.0 * t2) * y[k + 1] +
         (t3 - t2) * h[k] * d[k + 1];
}

int NumParameters(CurveForm form) {
  switch (form) {
    case CurveForm::kLinear:
    case CurveForm::kExponential:
      return 2;
    case CurveForm::kLogistic:
    case CurveForm::kGab:
      return 3;
    case CurveForm::kLogistic4:
    case CurveForm::kGabOffset:
      return 4;
    case CurveForm::kMonotone:
      return 0;  // as many as it has knots
  }
  return 0;
}

// The parameters the curve is linear in (amplitudes, a wet limit): solved
// for in closed form during the global search.
std::vector<std::size_t> LinearParameters(CurveForm form) {
  if (form == CurveForm::kLogistic4 || form == CurveForm::kGabOffset) return {0, 3};
  return {0};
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
    case CurveForm::kLogistic4:
      return {{-inf, -50.0, 0.5, -inf}, {inf, 150.0, 100.0, inf}};
    case CurveForm::kGabOffset:
      return {{-inf, 0.01, 0.01, -inf}, {inf, 1000.0, 0.99, inf}};
    case CurveForm::kMonotone:
      break;
  }
  return {};
}

// Starting points: a few spread over the ranges that data between 0 and 100 % RH can tell apart.
std::vector<std::vector<double>> StartingPoints(CurveForm form, std::span<const HumidityPoint> points) {
  double phi_max = 0.0;
  for (const auto& p : points)
    if (std::abs(p.work_function_difference_eV) > std::abs(phi_max)) phi_max = p.work_function_difference_eV;
  // The wettest humidity's value: a start for the wet limit.
  const auto wettest = std::max_element(points.begin(), points.end(), [](const auto& a, const auto& b) {
    return a.rh_percent < b.rh_percent;
  });
  const double phi_wet = wettest == points.end() ? 0.0 : wettest->work_function_difference_eV;
  switch (form) {
    case CurveForm::kLinear:
      return {{phi_max, 0.0}};
    case CurveForm::kExponential:
      return {{phi_max, 20.0}, {phi_max, 60.0}, {phi_max, 200.0}};
    case CurveForm::kLogistic:
      return {{phi_max, 30.0, 10.0}, {phi_max, 50.0, 10.0}, {phi_max, 70.0, 10.0}, {phi_max, 50.0, 30.0}};
    case CurveForm::kGab:
      return {{phi_max, 10.0, 0.7}, {phi_max, 1.0, 0.9}, {phi_max, 100.0, 0.5}, {phi_max, 10.0, 0.95}};
    case CurveForm::kLogistic4:
      return {{phi_max, 30.0, 10.0, phi_wet}, {phi_max, 50.0, 10.0, phi_wet}, {phi_max, 70.0, 10.0, phi_wet},
              {phi_max, 50.0, 30.0, 0.0}};
    case CurveForm::kGabOffset:
      return {{phi_max, 10.0, 0.7, phi_wet}, {phi_max, 1.0, 0.9, phi_wet}, {phi_max, 100.0, 0.5, 0.0}};
    case CurveForm::kMonotone:
      break;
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
  fit.num_parameters = K;
  fit.p_value = fit.num_points > K ? ChiSquareSurvival(fit.chi2, fit.num_points - K) : kNaN;
  fit.standard_errors.assign(K, kNaN);
  fit.covariance.assign(K * K, kNaN);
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
    if (covariance.Compute(blocks, &problem) && covariance.GetCovarianceBlock(p.data(), p.data(), c.data())) {
      for (int k = 0; k < K; ++k)
        // At a bound the covariance of the unbounded problem says nothing.
        fit.standard_errors[k] = c[k * K + k] > 0.0 && !on_bound[k] ? std::sqrt(c[k * K + k]) : kNaN;
      for (int i = 0; i < K; ++i)
        for (int j = 0; j < K; ++j)
          if (!on_bound[i] && !on_bound[j]) fit.covariance[i * K + j] = c[i * K + j];
    }
  }
  return fit;
}

CurveFit SolveFrom(CurveForm form, std::span<const HumidityPoint> points, const std::vector<double>& start,
                   bool with_covariance) {
  switch (NumParameters(form)) {
    case 2: return Solve<2>(form, points, start, with_covariance);
    case 3: return Solve<3>(form, points, start, with_covariance);
    default: return Solve<4>(form, points, start, with_covariance);
  }
}

CurveFit FitFrom(CurveForm form, std::span<const HumidityPoint> points, bool with_covariance) {
  CurveFit best;
  bool have = false;
  std::vector<std::vector<double>> starts = StartingPoints(form, points);
  starts.insert(starts.begin(), GlobalSearchStart(form, points));
  for (const auto& start : starts) {
    CurveFit fit = SolveFrom(form, points, start, false);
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
// Every form is linear in its amplitude (phi0, or a; and the wet limit of
// the forms that have one) for given shape parameters: the best amplitudes
// are a weighted linear least squares, so the global search runs over the
// shape parameters alone (variable projection) and no box is needed for the
// amplitudes.
struct Projected {
  std::vector<double> amplitudes;
  double chi2 = HUGE_VAL;
};

Projected ProjectAmplitudes(CurveForm form, std::span<const HumidityPoint> points, std::vector<double> p) {
  const std::vector<std::size_t> lin = LinearParameters(form);
  const std::size_t m = lin.size();
  // The basis: the curve with one linear parameter 1 and the others 0.
  std::vector<std::vector<double>> g(m, std::vector<double>(points.size()));
  for (std::size_t a = 0; a < m; ++a) {
    for (const std::size_t j : lin) p[j] = 0.0;
    p[lin[a]] = 1.0;
    for (std::size_t i = 0; i < points.size(); ++i) g[a][i] = CurveValue(form, p.data(), points[i].rh_percent);
  }
  double A[2][2] = {{0, 0}, {0, 0}}, b[2] = {0, 0};
  for (std::size_t i = 0; i < points.size(); ++i) {
    const double w = 1.0 / (points[i].standard_error_eV * points[i].standard_error_eV);
    for (std::size_t a = 0; a < m; ++a) {
      b[a] += w * g[a][i] * points[i].work_function_difference_eV;
      for (std::size_t c = 0; c < m; ++c) A[a][c] += w * g[a][i] * g[c][i];
    }
  }
  Projected out;
  std::vector<double> x(m);
  if (m == 1) {
    if (!(A[0][0] > 0.0) || !std::isfinite(A[0][0])) return out;
    x[0] = b[0] / A[0][0];
  } else {
    const double det = A[0][0] * A[1][1] - A[0][1] * A[1][0];
    if (!(std::abs(det) > 1e-300) || !std::isfinite(det)) return out;
    x[0] = (A[1][1] * b[0] - A[0][1] * b[1]) / det;
    x[1] = (A[0][0] * b[1] - A[1][0] * b[0]) / det;
  }
  for (std::size_t a = 0; a < m; ++a) p[lin[a]] = x[a];
  out.amplitudes = x;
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
  const std::vector<std::size_t> lin = LinearParameters(form);
  // The shape parameters, those that span decades (RH_e, the logistic
  // width, GAB's C) in their logarithm, so that the search spends its
  // samples evenly over the decades.
  std::vector<std::size_t> shape;
  for (std::size_t j = 0; j < static_cast<std::size_t>(k); ++j)
    if (std::find(lin.begin(), lin.end(), j) == lin.end()) shape.push_back(j);
  std::vector<bool> logarithmic(static_cast<std::size_t>(k), false);
  if (form == CurveForm::kExponential) logarithmic[1] = true;
  if (form == CurveForm::kLogistic || form == CurveForm::kLogistic4) logarithmic[2] = true;
  if (form == CurveForm::kGab || form == CurveForm::kGabOffset) logarithmic[1] = true;
  std::vector<double> lower, upper;
  for (const std::size_t j : shape) {
    lower.push_back(logarithmic[j] ? std::log(bounds.lower[j]) : bounds.lower[j]);
    upper.push_back(logarithmic[j] ? std::log(bounds.upper[j]) : bounds.upper[j]);
  }
  struct Objective {
    CurveForm form;
    std::span<const HumidityPoint> points;
    const std::vector<bool>* logarithmic;
    const std::vector<std::size_t>* shape;
    int k;
    std::vector<double> Parameters(const std::vector<double>& y) const {
      std::vector<double> p(static_cast<std::size_t>(k), 1.0);
      for (std::size_t a = 0; a < y.size(); ++a) {
        const std::size_t j = (*shape)[a];
        p[j] = (*logarithmic)[j] ? std::exp(y[a]) : y[a];
      }
      return p;
    }
  } objective{form, points, &logarithmic, &shape, k};
  // Controlled random search with local mutation: derivative-free, bounded,
  // and with a fixed seed the same start every time.
  nlopt::srand(20261218);
  nlopt::opt opt(nlopt::GN_CRS2_LM, static_cast<unsigned>(shape.size()));
  opt.set_lower_bounds(lower);
  opt.set_upper_bounds(upper);
  opt.set_min_objective(
      [](const std::vector<double>& y, std::vector<double>& /*grad*/, void* data) {
        const auto* o = static_cast<const Objective*>(data);
        return ProjectAmplitudes(o->form, o->points, o->Parameters(y)).chi2;
      },
      &objective);
  opt.set_maxeval(1000 * static_cast<int>(shape.size()));
  std::vector<double> y(lower.size());
  for (std::size_t j = 0; j < y.size(); ++j) y[j] = 0.5 * (lower[j] + upper[j]);
  double chi2 = 0.0;
  try {
    opt.optimize(y, chi2);
  } catch (const std::exception&) {
    // NLopt stops on round-off or its own limits; y is then its best point so far.
  }
  std::vector<double> p = objective.Parameters(y);
  const Projected best = ProjectAmplitudes(form, points, p);
  for (std::size_t a = 0; a < lin.size() && a < best.amplitudes.size(); ++a) p[lin[a]] = best.amplitudes[a];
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
    case CurveForm::kLogistic4: return "logistic4";
    case CurveForm::kGabOffset: return "gab_offset";
    case CurveForm::kMonotone: return "monotone";
  }
  return "?";
}

bool CurveFormOf(const std::string& name, CurveForm& form) {
  for (const CurveForm f : {CurveForm::kLinear, CurveForm::kExponential, CurveForm::kLogistic, CurveForm::kGab,
                            CurveForm::kLogistic4, CurveForm::kGabOffset, CurveForm::kMonotone})
    if (CurveFormName(f) == name) {
      form = f;
      return true;
    }
  return false;
}

std::vector<std::string> CurveParameterNames(CurveForm form, std::size_t knots) {
  switch (form) {
    case CurveForm::kLinear: return {"a_eV", "b_eV_per_percent"};
    case CurveForm::kExponential: return {"phi0_eV", "rh_e_percent"};
    case CurveForm::kLogistic: return {"phi0_eV", "rh_50_percent", "width_percent"};
    case CurveForm::kGab: return {"phi0_eV", "gab_c", "gab_k"};
    case CurveForm::kLogistic4: return {"phi_dry_eV", "rh_50_percent", "width_percent", "phi_wet_eV"};
    case CurveForm::kGabOffset: return {"phi0_eV", "gab_c", "gab_k", "phi_wet_eV"};
    case CurveForm::kMonotone: {
      std::vector<std::string> names;
      for (std::size_t k = 0; k < knots; ++k) names.push_back("rh_" + std::to_string(k + 1) + "_percent");
      for (std::size_t k = 0; k < knots; ++k) names.push_back("delta_phi_" + std::to_string(k + 1) + "_eV");
      return names;
    }
  }
  return {};
}

double EvaluateCurve(CurveForm form, std::span<const double> parameters, double rh_percent) {
  if (form == CurveForm::kMonotone) {
    const std::size_t n = parameters.size() / 2;
    if (n == 0 || parameters.size() != 2 * n) return kNaN;
    return MonotoneValue(parameters.subspan(0, n), parameters.subspan(n, n), rh_percent);
  }
  if (static_cast<int>(parameters.size()) != NumParameters(form)) return kNaN;
  return CurveValue(form, parameters.data(), rh_percent);
}

std::vector<double> CurveGradient(CurveForm form, std::span<const double> parameters, double rh_percent) {
  std::vector<double> g(parameters.size(), 0.0);
  if (form == CurveForm::kMonotone) {
    // The values by central differences (the cubic's slopes are not linear
    // in them); the knot humidities are not fitted.
    const std::size_t n = parameters.size() / 2;
    std::vector<double> p(parameters.begin(), parameters.end());
    for (std::size_t k = n; k < 2 * n; ++k) {
      const double h = 1e-6 * std::max(1e-3, std::abs(p[k]));
      const double keep = p[k];
      p[k] = keep + h;
      const double up = EvaluateCurve(form, p, rh_percent);
      p[k] = keep - h;
      const double down = EvaluateCurve(form, p, rh_percent);
      p[k] = keep;
      g[k] = (up - down) / (2.0 * h);
    }
    return g;
  }
  const int k = NumParameters(form);
  if (static_cast<int>(parameters.size()) != k) return std::vector<double>(parameters.size(), kNaN);
  using Jet = ceres::Jet<double, 4>;
  std::array<Jet, 4> p;
  for (int j = 0; j < k; ++j) p[static_cast<std::size_t>(j)] = Jet(parameters[static_cast<std::size_t>(j)], j);
  const Jet v = CurveValue(form, p.data(), rh_percent);
  for (int j = 0; j < k; ++j) g[static_cast<std::size_t>(j)] = v.v[j];
  return g;
}

double CurveSigma(CurveForm form, std::span<const double> parameters, std::span<const double> covariance,
                  double rh_percent) {
  const std::size_t k = parameters.size();
  if (covariance.size() != k * k) return kNaN;
  const std::vector<double> g = CurveGradient(form, parameters, rh_percent);
  double var = 0.0;
  for (std::size_t i = 0; i < k; ++i) {
    if (g[i] == 0.0) continue;
    for (std::size_t j = 0; j < k; ++j)
      if (g[j] != 0.0) var += g[i] * covariance[i * k + j] * g[j];
  }
  return std::isfinite(var) ? std::sqrt(std::max(var, 0.0)) : kNaN;
}

CurveFit MonotoneCurve(std::span<const HumidityPoint> points) {
  if (points.size() < 2) throw InputError("the monotone curve needs at least 2 humidities, got " + std::to_string(points.size()));
  std::vector<HumidityPoint> sorted(points.begin(), points.end());
  std::sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) { return a.rh_percent < b.rh_percent; });
  const std::size_t n = sorted.size();
  // The direction: the sign of the weighted least-squares slope.
  const std::vector<double> line = LinearLeastSquares(sorted);
  const double sign = line[1] > 0.0 ? 1.0 : -1.0;  // +1: rising with RH
  // Pool adjacent violators on sign * value (made non-decreasing), weights 1/se^2.
  struct Block {
    double mean, weight;
    std::size_t first, count;
  };
  std::vector<Block> blocks;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = 1.0 / (sorted[i].standard_error_eV * sorted[i].standard_error_eV);
    blocks.push_back({sign * sorted[i].work_function_difference_eV, w, i, 1});
    while (blocks.size() > 1 && blocks[blocks.size() - 2].mean > blocks.back().mean) {
      Block top = blocks.back();
      blocks.pop_back();
      Block& below = blocks.back();
      below.mean = (below.mean * below.weight + top.mean * top.weight) / (below.weight + top.weight);
      below.weight += top.weight;
      below.count += top.count;
    }
  }
  CurveFit fit;
  fit.form = CurveForm::kMonotone;
  fit.num_points = static_cast<int>(n);
  fit.num_parameters = static_cast<int>(blocks.size());
  fit.parameters.assign(2 * n, 0.0);
  fit.standard_errors.assign(2 * n, 0.0);
  fit.covariance.assign(4 * n * n, 0.0);
  for (std::size_t i = 0; i < n; ++i) fit.parameters[i] = sorted[i].rh_percent;
  for (const Block& b : blocks)
    for (std::size_t i = b.first; i < b.first + b.count; ++i) {
      fit.parameters[n + i] = sign * b.mean;
      fit.standard_errors[n + i] = std::sqrt(1.0 / b.weight);
      for (std::size_t j = b.first; j < b.first + b.count; ++j) fit.covariance[(n + i) * 2 * n + (n + j)] = 1.0 / b.weight;
    }
  for (std::size_t i = 0; i < n; ++i) {
    const double r = (fit.parameters[n + i] - sorted[i].work_function_difference_eV) / sorted[i].standard_error_eV;
    fit.chi2 += r * r;
  }
  fit.p_value = fit.num_points > fit.num_parameters ? ChiSquareSurvival(fit.chi2, fit.num_points - fit.num_parameters) : kNaN;
  fit.bic = fit.chi2 + fit.num_parameters * std::log(static_cast<double>(n));
  fit.converged = true;
  return fit;
}

std::optional<CurveChoice> ChooseCurve(std::span<const CurveFit> fits, std::span<const HumidityPoint> points) {
  auto fmt = [](double v) {
    char text[32];
    std::snprintf(text, sizeof(text), "%.3g", v);
    return std::string(text);
  };
  auto judged = [&](const CurveFit& f) {
    return CurveFormName(f.form) + " (" + std::to_string(f.num_parameters) + " parameters, chi^2/dof " +
           fmt(f.reduced_chi2()) + ", p = " + fmt(f.p_value) + ", BIC " + fmt(f.bic) + ")";
  };
  // The closed forms that could be tested (a degree of freedom left), the
  // closest of them, and the one chosen among those that pass.
  const CurveFit* closest = nullptr;
  const CurveFit* chosen = nullptr;
  for (const CurveFit& f : fits) {
    if (f.form == CurveForm::kMonotone || !f.converged || std::isnan(f.p_value)) continue;
    if (!closest || f.p_value > closest->p_value) closest = &f;
    if (!f.passes()) continue;
    if (!chosen || f.num_parameters < chosen->num_parameters ||
        (f.num_parameters == chosen->num_parameters && f.bic < chosen->bic))
      chosen = &f;
  }
  if (!closest || points.size() < 2) return std::nullopt;
  const CurveFit* best_aicc = !fits.empty() && fits.front().selectable() ? &fits.front() : nullptr;
  CurveChoice choice;
  if (chosen) {
    choice.curve = *chosen;
    choice.criterion = kFormChoiceCriterion;
    choice.reason = "of the forms that pass their goodness-of-fit test (p >= 0.01 against the per-humidity standard "
                    "errors), the one with the fewest parameters, then the lowest BIC: " +
                    judged(*chosen);
    // Say what the AICc ranking alone would have taken, when it differs.
    if (best_aicc && best_aicc->form != chosen->form)
      choice.reason += "; the best by AICc, " + judged(*best_aicc) +
                       (best_aicc->passes() ? ", passes too" : ", fails its test");
    return choice;
  }
  choice.curve = MonotoneCurve(points);
  choice.no_form_passes = true;
  choice.criterion = kMonotoneChoiceCriterion;
  choice.reason = "no form describes the per-humidity values: every form tested fails (p < 0.01), even the closest, " +
                  judged(*closest) + "; the monotone curve through them is used instead";
  // Forms with as many parameters as humidities cannot be tested: named,
  // so that a researcher knows they were not judged.
  std::string untested;
  for (const CurveFit& f : fits)
    if (f.form != CurveForm::kMonotone && f.converged && std::isnan(f.p_value))
      untested += (untested.empty() ? "" : ", ") + CurveFormName(f.form);
  if (!untested.empty())
    choice.reason += "; " + untested + " (as many parameters as humidities) cannot be tested";
  return choice;
}

CurveFit FitHumidityCurve(CurveForm form, std::span<const HumidityPoint> points) {
  if (form == CurveForm::kMonotone) return MonotoneCurve(points);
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
  fit.bic = fit.chi2 + k * std::log(static_cast<double>(n));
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
