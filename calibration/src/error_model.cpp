// The error model of error_model.hpp: the Birge ratio's interval, the
// scale-free F-test, Bonferroni-normal bad readings and the pooled variance.
#include "tribo/calibration/error_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

#include "tribo/calibration/statistics.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

SigmaScale EstimateSigmaScale(double chi2, int dof, double confidence) {
  SigmaScale s;
  s.confidence = confidence;
  s.dof = dof;
  if (dof <= 0 || !(chi2 >= 0.0) || !(confidence > 0.0 && confidence < 1.0)) {
    s.birge_ratio = s.lower = s.upper = std::numeric_limits<double>::quiet_NaN();
    return s;
  }
  const double tail = 0.5 * (1.0 - confidence);
  s.birge_ratio = std::sqrt(chi2 / dof);
  // chi2 / scale^2 ~ chi^2(dof): the scale is large when chi2 sits in the
  // distribution's upper tail.
  s.lower = std::sqrt(chi2 / ChiSquareUpperQuantile(tail, dof));
  s.upper = std::sqrt(chi2 / ChiSquareUpperQuantile(1.0 - tail, dof));
  return s;
}

double ScaleFreeImprovementPValue(double chi2_simple, int fitted_simple, double chi2_rich, int fitted_rich,
                                  int readings) {
  const int extra = fitted_rich - fitted_simple, rest = readings - fitted_rich;
  if (rest <= 0 || std::isnan(chi2_simple) || std::isnan(chi2_rich)) return std::numeric_limits<double>::quiet_NaN();
  if (extra <= 0 || !(chi2_simple > chi2_rich)) return 1.0;
  if (!(chi2_rich > 0.0)) return 0.0;
  const double f = ((chi2_simple - chi2_rich) / extra) / (chi2_rich / rest);
  return FSurvival(f, extra, rest);
}

double BadReadingThreshold(int readings, double family_significance) {
  const double per_reading = family_significance / std::max(1, readings);
  return NormalUpperQuantile(0.5 * per_reading);
}

std::vector<BadReading> FindBadReadings(std::span<const double> standardized_residuals, double family_significance,
                                        std::size_t max_listed) {
  const double threshold = BadReadingThreshold(static_cast<int>(standardized_residuals.size()), family_significance);
  std::vector<BadReading> out;
  std::vector<bool> listed(standardized_residuals.size(), false);
  while (out.size() < max_listed) {
    std::size_t worst = standardized_residuals.size();
    for (std::size_t i = 0; i < standardized_residuals.size(); ++i)
      if (!listed[i] && std::isfinite(standardized_residuals[i]) &&
          (worst == standardized_residuals.size() ||
           std::abs(standardized_residuals[i]) > std::abs(standardized_residuals[worst])))
        worst = i;
    if (worst == standardized_residuals.size() || !(std::abs(standardized_residuals[worst]) > threshold)) break;
    listed[worst] = true;
    out.push_back({worst, standardized_residuals[worst]});
  }
  return out;
}

double PooledVariance::SigmaOfReading(double q_per_m_uC_per_kg) const {
  return std::hypot(relative * q_per_m_uC_per_kg, floor_uC_per_kg);
}

double PooledVariance::SigmaOfMean(double q_per_m_uC_per_kg, int readings) const {
  return SigmaOfReading(q_per_m_uC_per_kg) / std::sqrt(static_cast<double>(std::max(1, readings)));
}

double PooledVariance::GoodnessOfFitPValue(double chi2, int fit_dof) const {
  if (fit_dof <= 0 || dof <= 0) return std::numeric_limits<double>::quiet_NaN();
  return FSurvival(chi2 / fit_dof, fit_dof, dof);
}

std::string PooledVariance::Describe() const {
  std::ostringstream s;
  s.precision(3);
  s << "sqrt((" << relative << " q/m)^2 + (" << floor_uC_per_kg << " uC/kg)^2), " << dof << " dof";
  return s.str();
}

namespace {

// Twice the negative log-likelihood of the groups' sample variances under
// sigma^2 = a m^2 + b, constants dropped: sum of nu (ln sigma^2 + s^2 / sigma^2).
double Deviance(std::span<const ReplicateGroup> groups, double a, double b) {
  double d = 0.0;
  for (const auto& g : groups) {
    const double var = a * g.mean_uC_per_kg * g.mean_uC_per_kg + b;
    if (!(var > 0.0)) return std::numeric_limits<double>::infinity();
    d += (g.readings - 1) * (std::log(var) + g.sample_variance / var);
  }
  return d;
}

}  // namespace

PooledVariance FitPooledVariance(std::span<const ReplicateGroup> input) {
  std::vector<ReplicateGroup> groups;
  for (const auto& g : input)
    if (g.readings >= 2 && std::isfinite(g.sample_variance) && g.sample_variance >= 0.0 &&
        std::isfinite(g.mean_uC_per_kg))
      groups.push_back(g);
  if (groups.size() < 3)
    throw InputError("a pooled variance needs at least 3 conditions with 2 or more replicates; got " +
                     std::to_string(groups.size()));
  double nu = 0.0, nu_var = 0.0, nu_rel = 0.0, nu_m2 = 0.0;
  for (const auto& g : groups) {
    const double n = g.readings - 1, m2 = g.mean_uC_per_kg * g.mean_uC_per_kg;
    nu += n;
    nu_var += n * g.sample_variance;
    nu_m2 += n * m2;
    if (m2 > 0.0) nu_rel += n * g.sample_variance / m2;
  }
  if (!(nu_var > 0.0)) throw InputError("every condition's replicates agree exactly: their variance is 0");
  // The two laws of one constant have their maximum in closed form.
  struct Candidate {
    double a, b, deviance;
    int constants;
  };
  std::vector<Candidate> candidates;
  const double b_only = nu_var / nu;
  candidates.push_back({0.0, b_only, Deviance(groups, 0.0, b_only), 1});
  const double a_only = nu_rel / nu;
  if (a_only > 0.0) candidates.push_back({a_only, 0.0, Deviance(groups, a_only, 0.0), 1});
  // Both constants: a grid in ln a, ln b about the pooled scales, then a
  // pattern search (halving steps) from its best point.
  const double a_scale = nu_var / std::max(nu_m2, 1e-300);
  double best_u = 0.0, best_v = 0.0, best = std::numeric_limits<double>::infinity();
  for (int i = 0; i <= 24; ++i)
    for (int j = 0; j <= 24; ++j) {
      const double u = std::log(a_scale) + (i - 20) * 0.5, v = std::log(b_only) + (j - 20) * 0.5;
      const double d = Deviance(groups, std::exp(u), std::exp(v));
      if (d < best) best = d, best_u = u, best_v = v;
    }
  for (double step = 0.25; step > 1e-7;) {
    bool moved = false;
    for (const auto& [du, dv] : {std::pair{step, 0.0}, {-step, 0.0}, {0.0, step}, {0.0, -step}}) {
      const double d = Deviance(groups, std::exp(best_u + du), std::exp(best_v + dv));
      if (d < best) {
        best = d, best_u += du, best_v += dv, moved = true;
        break;
      }
    }
    if (!moved) step *= 0.5;
  }
  // Two constants are kept only when they beat the better one-constant law
  // (a constant pushed to 0 by the search is that law).
  candidates.push_back({std::exp(best_u), std::exp(best_v), best, 2});
  const auto chosen = std::min_element(candidates.begin(), candidates.end(), [](const Candidate& x, const Candidate& y) {
    return x.deviance < y.deviance - 1e-9 * std::abs(y.deviance) ||
           (std::abs(x.deviance - y.deviance) <= 1e-9 * std::abs(y.deviance) && x.constants < y.constants);
  });
  PooledVariance out;
  out.relative = std::sqrt(chosen->a);
  out.floor_uC_per_kg = std::sqrt(chosen->b);
  out.dof = static_cast<int>(nu) - chosen->constants;
  return out;
}

}  // namespace tribo::calibration
