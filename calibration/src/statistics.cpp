// The chi^2 survival function of the goodness-of-fit tests (statistics.hpp).
#include "tribo/calibration/statistics.hpp"

#include <algorithm>
#include <cmath>

namespace tribo::calibration {
namespace {

// Regularized lower incomplete gamma P(a, x) by its series (x < a + 1), and
// the upper Q(a, x) by its continued fraction (Lentz) otherwise.
double GammaP(double a, double x) {
  if (x <= 0.0) return 0.0;
  const double log_prefactor = -x + a * std::log(x) - std::lgamma(a);
  if (x < a + 1.0) {
    double term = 1.0 / a, sum = term;
    for (int n = 1; n < 1000; ++n) {
      term *= x / (a + n);
      sum += term;
      if (std::abs(term) < std::abs(sum) * 1e-15) break;
    }
    return std::min(1.0, sum * std::exp(log_prefactor));
  }
  constexpr double tiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / tiny, d = 1.0 / b, h = d;
  for (int n = 1; n < 1000; ++n) {
    const double an = -n * (n - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < 1e-15) break;
  }
  return std::max(0.0, 1.0 - std::exp(log_prefactor) * h);
}

}  // namespace

double ChiSquareSurvival(double chi2, double dof) {
  if (dof <= 0.0) return 1.0;
  if (!(chi2 > 0.0)) return 1.0;
  return 1.0 - GammaP(0.5 * dof, 0.5 * chi2);
}

}  // namespace tribo::calibration
