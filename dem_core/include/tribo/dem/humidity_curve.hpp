// A tabulated work-function difference against relative humidity, Delta
// phi(RH), interpolated piecewise linearly (DESIGN.md sec. 2.5): how a run at
// a given RH gets its Delta phi before the calibration fits a curve form.
#pragma once

#include <span>
#include <string>
#include <vector>

namespace tribo::dem {

// Points (RH_k, Delta phi_k), k = 0..n-1, n >= 2, with RH strictly increasing
// within [0, 100] %. Between two points Delta phi is linear in RH; outside
// [RH_0, RH_{n-1}] the curve is not defined (no extrapolation: a curve
// measured at 20-80 % says nothing about 95 %).
class HumidityCurve {
 public:
  // Throws ConfigError with the message of Validate() for invalid points.
  HumidityCurve(std::vector<double> rh_percent, std::vector<double> work_function_difference_eV);

  // Empty when the points form a valid curve; else one message naming the
  // config key (charging.humidity_curve.*), the rule and the value.
  static std::string Validate(std::span<const double> rh_percent,
                              std::span<const double> work_function_difference_eV);

  // Delta phi in eV at `rh_percent`; exact at the tabulated points. Throws
  // ConfigError (naming charging.relative_humidity_percent and the tabulated
  // range) when rh_percent is outside [min_rh_percent(), max_rh_percent()].
  double Evaluate(double rh_percent) const;
  // Whether Evaluate accepts rh_percent.
  bool Covers(double rh_percent) const {
    return rh_percent >= rh_percent_.front() && rh_percent <= rh_percent_.back();
  }

  double min_rh_percent() const { return rh_percent_.front(); }
  double max_rh_percent() const { return rh_percent_.back(); }
  std::span<const double> rh_percent() const { return rh_percent_; }
  std::span<const double> work_function_difference_eV() const { return work_function_difference_eV_; }

 private:
  std::vector<double> rh_percent_;
  std::vector<double> work_function_difference_eV_;
};

}  // namespace tribo::dem
