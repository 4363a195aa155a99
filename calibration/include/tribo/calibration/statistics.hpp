// The distributions the calibration's goodness-of-fit tests and its error
// model need (tribo/calibration/error_model.hpp).
#pragma once

namespace tribo::calibration {

// Upper tail of the chi^2 distribution, P(X >= chi2) for `dof` degrees of
// freedom (regularized incomplete gamma; 1 for dof <= 0).
double ChiSquareSurvival(double chi2, double dof);
// The chi^2 value whose upper tail is `p` for `dof` degrees of freedom
// (p in (0, 1), dof > 0); the inverse of ChiSquareSurvival, to 1e-12 relative.
double ChiSquareUpperQuantile(double p, double dof);

// Upper tail of the standard normal distribution, P(Z >= z).
double NormalSurvival(double z);
// The z whose upper tail is `p` (p in (0, 1)): NormalSurvival(z) = p.
double NormalUpperQuantile(double p);

// Regularized incomplete beta I_x(a, b) for a, b > 0 and x in [0, 1].
double RegularizedBeta(double x, double a, double b);
// Upper tail of Fisher's F distribution with (d1, d2) degrees of freedom,
// P(F >= f) (1 for f <= 0; NaN for a NaN f or degrees of freedom <= 0).
double FSurvival(double f, double d1, double d2);
// Two-sided tail of Student's t with `dof` degrees of freedom, P(|T| >= |t|)
// (NaN for a NaN t or dof <= 0).
double StudentTTwoSided(double t, double dof);

// The Clopper-Pearson interval of a binomial rate: `successes` of `trials`
// (0 <= successes <= trials, trials >= 1) at `confidence` in (0, 1). Exact,
// hence conservative: it covers the true rate at least that often.
struct RateInterval {
  double rate = 0.0, lower = 0.0, upper = 1.0;
};
RateInterval ClopperPearson(int successes, int trials, double confidence = 0.95);

}  // namespace tribo::calibration
