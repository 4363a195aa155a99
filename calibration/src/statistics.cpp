// The distributions of statistics.hpp: incomplete gamma and beta functions
// and the quantiles found from them by bisection.
#include "tribo/calibration/statistics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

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

// Continued fraction of the incomplete beta (modified Lentz), valid for
// x < (a + 1) / (a + b + 2); the other side by symmetry.
double BetaContinuedFraction(double x, double a, double b) {
  constexpr double tiny = 1e-300;
  double c = 1.0, d = 1.0 - (a + b) * x / (a + 1.0);
  if (std::abs(d) < tiny) d = tiny;
  d = 1.0 / d;
  double h = d;
  for (int m = 1; m < 10000; ++m) {
    const double m2 = 2.0 * m;
    double an = m * (b - m) * x / ((a + m2 - 1.0) * (a + m2));
    d = 1.0 + an * d;
    if (std::abs(d) < tiny) d = tiny;
    c = 1.0 + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    h *= d * c;
    an = -(a + m) * (a + b + m) * x / ((a + m2) * (a + m2 + 1.0));
    d = 1.0 + an * d;
    if (std::abs(d) < tiny) d = tiny;
    c = 1.0 + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < 1e-15) break;
  }
  return h;
}

// The root of a decreasing function `survival` of x in (lo, hi) where it
// equals p, by bisection in log x (the quantiles span decades).
template <class F>
double InvertSurvival(F survival, double p, double lo, double hi) {
  while (survival(hi) > p && hi < 1e300) hi *= 4.0;
  while (survival(lo) < p && lo > 1e-300) lo /= 4.0;
  for (int i = 0; i < 200 && hi - lo > 1e-13 * hi; ++i) {
    const double mid = std::sqrt(lo * hi);
    (survival(mid) > p ? lo : hi) = mid;
  }
  return std::sqrt(lo * hi);
}

}  // namespace

double ChiSquareSurvival(double chi2, double dof) {
  if (dof <= 0.0) return 1.0;
  if (!(chi2 > 0.0)) return 1.0;
  return 1.0 - GammaP(0.5 * dof, 0.5 * chi2);
}

double ChiSquareUpperQuantile(double p, double dof) {
  if (!(p > 0.0 && p < 1.0) || !(dof > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  return InvertSurvival([dof](double x) { return ChiSquareSurvival(x, dof); }, p, 1e-3 * dof, 4.0 * dof + 10.0);
}

double NormalSurvival(double z) { return 0.5 * std::erfc(z / std::sqrt(2.0)); }

double NormalUpperQuantile(double p) {
  if (!(p > 0.0 && p < 1.0)) return std::numeric_limits<double>::quiet_NaN();
  if (p > 0.5) return -NormalUpperQuantile(1.0 - p);
  if (p == 0.5) return 0.0;
  return InvertSurvival(NormalSurvival, p, 1e-8, 40.0);
}

double RegularizedBeta(double x, double a, double b) {
  if (!(x > 0.0)) return 0.0;
  if (!(x < 1.0)) return 1.0;
  const double log_front = std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) + a * std::log(x) + b * std::log1p(-x);
  if (x < (a + 1.0) / (a + b + 2.0)) return std::exp(log_front) * BetaContinuedFraction(x, a, b) / a;
  return 1.0 - std::exp(log_front) * BetaContinuedFraction(1.0 - x, b, a) / b;
}

double FSurvival(double f, double d1, double d2) {
  if (std::isnan(f) || !(d1 > 0.0) || !(d2 > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  if (!(f > 0.0)) return 1.0;
  return RegularizedBeta(d2 / (d2 + d1 * f), 0.5 * d2, 0.5 * d1);
}

double StudentTTwoSided(double t, double dof) {
  if (std::isnan(t) || !(dof > 0.0)) return std::numeric_limits<double>::quiet_NaN();
  return RegularizedBeta(dof / (dof + t * t), 0.5 * dof, 0.5);
}

RateInterval ClopperPearson(int successes, int trials, double confidence) {
  RateInterval out;
  if (trials < 1 || successes < 0 || successes > trials || !(confidence > 0.0 && confidence < 1.0)) {
    out.rate = out.lower = out.upper = std::numeric_limits<double>::quiet_NaN();
    return out;
  }
  const double tail = 0.5 * (1.0 - confidence), k = successes, n = trials;
  out.rate = k / n;
  // The rates at which P(X >= k) and P(X <= k) equal the tail: the beta
  // quantiles, I_p(k, n - k + 1) = tail and I_p(k + 1, n - k) = 1 - tail, by
  // bisection (I_p rises with p).
  const auto solve = [](double a, double b, double target) {
    double lo = 0.0, hi = 1.0;
    for (int i = 0; i < 200 && hi - lo > 1e-15; ++i) {
      const double mid = 0.5 * (lo + hi);
      (RegularizedBeta(mid, a, b) < target ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
  };
  out.lower = successes == 0 ? 0.0 : solve(k, n - k + 1.0, tail);
  out.upper = successes == trials ? 1.0 : solve(k + 1.0, n - k, 1.0 - tail);
  return out;
}

}  // namespace tribo::calibration
