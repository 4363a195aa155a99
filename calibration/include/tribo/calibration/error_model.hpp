// A laboratory's uncertainties as the diagnosis weighs them (DESIGN.md,
// "Laboratory data and the decision"): the common scale by which the quoted
// sigma may be off (the Birge ratio), the readings too far from the model to
// belong to the noise, and a variance model pooled over all conditions for
// tables whose sigma comes from two or three replicates.
#pragma once

#include <cstddef>
#include <span>
#include <string>
#include <vector>

namespace tribo::calibration {

// The Birge ratio s = sqrt(chi^2 / dof) of a fit and its central interval:
// if the quoted sigma are all off by one factor, the true sigma are s times
// them, and chi^2 / s_true^2 follows chi^2 with `dof` degrees of freedom.
struct SigmaScale {
  double birge_ratio = 1.0;
  double lower = 0.0, upper = 0.0;   // the interval of the true scale at `confidence`
  double confidence = 0.95;
  int dof = 0;
  // The interval lies wholly above (below) 1: the quoted sigma look too
  // small (too large) by about birge_ratio.
  bool underestimated() const { return lower > 1.0; }
  bool overestimated() const { return upper < 1.0; }
};

// `chi2` of a fit with `dof` > 0 degrees of freedom; confidence in (0, 1).
SigmaScale EstimateSigmaScale(double chi2, int dof, double confidence = 0.95);

// The p-value of the improvement of a richer model (more fitted quantities)
// over a simpler one when the sigma's common scale is unknown: the F-test
// F = ((chi2_simple - chi2_rich) / (k_rich - k_simple)) / (chi2_rich / (n - k_rich)),
// which a wrong scale leaves unchanged. 1 when the rich model is no better
// or has no more quantities; NaN when n <= k_rich or a chi^2 is NaN.
double ScaleFreeImprovementPValue(double chi2_simple, int fitted_simple, double chi2_rich, int fitted_rich,
                                  int readings);

// The |z| beyond which a standardized residual is listed as a bad reading
// among `readings` of them: the two-sided normal quantile at
// family_significance / readings (Bonferroni), so that a table without a
// bad reading has one listed with probability at most family_significance.
double BadReadingThreshold(int readings, double family_significance = 0.05);

struct BadReading {
  std::size_t index = 0;   // into the residuals given
  double z = 0.0;          // its standardized residual
};

// The residuals beyond BadReadingThreshold(size), largest |z| first. Mask
// the worst and look again (outliers can hide each other): the threshold
// stays that of all the readings, and the search stops at the first pass
// that lists none, or after max_listed.
std::vector<BadReading> FindBadReadings(std::span<const double> standardized_residuals,
                                        double family_significance = 0.05, std::size_t max_listed = 5);

// A condition's replicates as a table without a sigma column pools them:
// their mean, their sample variance (n - 1 in the denominator) and count.
struct ReplicateGroup {
  double mean_uC_per_kg = 0.0;
  double sample_variance = 0.0;   // (uC/kg)^2
  int readings = 0;               // >= 2
};

// sigma of one reading = sqrt((relative q/m)^2 + floor^2), one law for the
// whole table, estimated by maximum likelihood from every condition's
// sample variance ((k - 1) s^2 / sigma^2 is chi^2 with k - 1 degrees of
// freedom). Pooled over the conditions it has many degrees of freedom, so it
// can stand in for exact sigma where the standard error of 2-3 replicates
// (1-2 degrees of freedom each) cannot.
struct PooledVariance {
  double relative = 0.0;            // >= 0
  double floor_uC_per_kg = 0.0;     // >= 0
  int dof = 0;                      // sum of (k - 1) over the conditions, less the law's fitted constants
  double SigmaOfReading(double q_per_m_uC_per_kg) const;
  // The standard uncertainty of the mean of `readings` replicates.
  double SigmaOfMean(double q_per_m_uC_per_kg, int readings) const;
  // The p-value of a fit's chi^2 with `fit_dof` degrees of freedom over
  // these conditions, with these sigma: chi2 / fit_dof against F(fit_dof,
  // dof), as if the law's error were one common scale (the replicates'
  // scatter is independent of their means). With a law of two constants
  // each condition's sigma is less certain than that, so the rate at which
  // a true model fails runs somewhat above the nominal level for few
  // replicates (error_model_test measures it). NaN when either dof is 0.
  double GoodnessOfFitPValue(double chi2, int fit_dof) const;
  std::string Describe() const;     // "sqrt((0.031 q/m)^2 + (0.048 uC/kg)^2), 118 dof"
};

// Throws tribo::InputError when fewer than 3 groups have 2 or more readings,
// or when every group's variance is 0.
PooledVariance FitPooledVariance(std::span<const ReplicateGroup> groups);

}  // namespace tribo::calibration
