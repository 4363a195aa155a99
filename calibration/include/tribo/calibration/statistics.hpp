// The distributions the calibration's goodness-of-fit tests need.
#pragma once

namespace tribo::calibration {

// Upper tail of the chi^2 distribution, P(X >= chi2) for `dof` degrees of
// freedom (regularized incomplete gamma; 1 for dof <= 0).
double ChiSquareSurvival(double chi2, double dof);

}  // namespace tribo::calibration
