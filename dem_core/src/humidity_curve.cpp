// Piecewise-linear Delta phi(RH) from tabulated points, with the checks that
// make the table a function of RH on [RH_0, RH_{n-1}].
#include "tribo/dem/humidity_curve.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "tribo/dem/errors.hpp"

namespace tribo::dem {

std::string HumidityCurve::Validate(std::span<const double> rh, std::span<const double> dphi) {
  std::ostringstream out;
  if (rh.size() < 2) {
    out << "charging.humidity_curve.rh_percent must hold at least 2 points; got " << rh.size();
    return out.str();
  }
  if (dphi.size() != rh.size()) {
    out << "charging.humidity_curve.work_function_difference_eV must hold as many points as "
           "charging.humidity_curve.rh_percent ("
        << rh.size() << "); got " << dphi.size();
    return out.str();
  }
  // Entries are numbered from 1, as a person counts them in the file.
  for (std::size_t k = 0; k < rh.size(); ++k) {
    if (!(rh[k] >= 0.0 && rh[k] <= 100.0)) {
      out << "charging.humidity_curve.rh_percent must be in [0, 100]; got " << rh[k] << " (entry " << k + 1
          << ")";
      return out.str();
    }
    if (k > 0 && !(rh[k] > rh[k - 1])) {
      out << "charging.humidity_curve.rh_percent must be strictly increasing; got " << rh[k] << " after "
          << rh[k - 1] << " (entries " << k << " and " << k + 1 << ")";
      return out.str();
    }
    if (!std::isfinite(dphi[k])) {
      out << "charging.humidity_curve.work_function_difference_eV must be finite; got " << dphi[k]
          << " (entry " << k + 1 << ")";
      return out.str();
    }
  }
  return {};
}

HumidityCurve::HumidityCurve(std::vector<double> rh_percent, std::vector<double> work_function_difference_eV)
    : rh_percent_(std::move(rh_percent)), work_function_difference_eV_(std::move(work_function_difference_eV)) {
  if (const std::string m = Validate(rh_percent_, work_function_difference_eV_); !m.empty()) throw ConfigError(m);
}

double HumidityCurve::Evaluate(double rh) const {
  if (!Covers(rh)) {
    std::ostringstream out;
    out << "charging.relative_humidity_percent must be within the range of charging.humidity_curve.rh_percent, ["
        << min_rh_percent() << ", " << max_rh_percent() << "]; got " << rh;
    throw ConfigError(out.str());
  }
  // Segment k holds RH_k <= rh < RH_{k+1}; the last point closes the last segment.
  const auto upper = std::upper_bound(rh_percent_.begin(), rh_percent_.end(), rh);
  const std::size_t k = upper == rh_percent_.end() ? rh_percent_.size() - 2
                                                   : static_cast<std::size_t>(upper - rh_percent_.begin()) - 1;
  const double x0 = rh_percent_[k], x1 = rh_percent_[k + 1];
  const double y0 = work_function_difference_eV_[k], y1 = work_function_difference_eV_[k + 1];
  if (rh == x1) return y1;
  return y0 + (y1 - y0) * ((rh - x0) / (x1 - x0));
}

}  // namespace tribo::dem
