// A program built against an installed tribocal (tests/install/check_install.sh):
// reads a table with tribo::calibration, fits a humidity curve to made-up
// per-humidity values, and evaluates a tribo::dem_core humidity curve.
#include <cstdio>

#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/humidity_curve_fit.hpp"
#include "tribo/dem/humidity_curve.hpp"

int main() {
  const auto table = tribo::calibration::ParseExperimentTable(
      "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n30,0.5,10,-4,0.2\n", "consumer.csv");
  std::vector<tribo::calibration::HumidityPoint> points;
  for (const double rh : {10.0, 30.0, 50.0, 70.0, 90.0}) points.push_back({rh, 0.9 - 0.008 * rh, 0.01});
  const auto line = tribo::calibration::FitHumidityCurve(tribo::calibration::CurveForm::kLinear, points);
  const tribo::dem::HumidityCurve curve({0.0, 100.0}, {0.9, 0.1});
  std::printf("rows %zu slope %.6f curve(50) %.3f\n", table.rows.size(), line.parameters[1], curve.Evaluate(50.0));
  return table.rows.size() == 1 && line.parameters[1] < -0.0079 && line.parameters[1] > -0.0081 ? 0 : 1;
}
