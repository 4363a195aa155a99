// What the baseline's residuals say: their map over RH x mass loading x part
// of the charging curve, and the tests of their structure (runs, trends).
#pragma once

#include <utility>
#include <vector>

#include "tribo/calibration/detail/diagnosis_layout.hpp"
#include "tribo/calibration/diagnosis.hpp"

namespace tribo::calibration::detail {

// Upper tail of the standard normal distribution, P(Z >= z).
double NormalUpper(double z);

// Pearson's r of x and y, and the two-sided p-value of r = 0 (Fisher's z);
// (0, 1) for fewer than 4 points or a constant series.
std::pair<double, double> Correlation(const std::vector<double>& x, const std::vector<double>& y);

// The part of the charging curve a time falls in, of a series whose last
// reading is at t_max: "start" (before a quarter), "rise" (before 0.6),
// "plateau".
const char* PhaseOf(double t, double t_max);

// The cells of the standardized residuals (predicted - reading) / sigma, one
// per humidity, mass loading and phase, in that order.
std::vector<ResidualCell> ResidualMap(const Layout& L, const std::vector<double>& predicted);

// Runs of one sign (in the order RH, mass loading, time), and the trends of
// the standardized residuals with time, mass loading and humidity.
std::vector<StructureTest> StructureTests(const Layout& L, const std::vector<double>& predicted);

}  // namespace tribo::calibration::detail
