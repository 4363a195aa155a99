#include "tribo/calibration/forward_model.hpp"

#include <algorithm>
#include <sstream>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

double ChargingResponse::At(double t) const {
  if (time_s.empty() || t < time_s.front() || t > time_s.back()) {
    std::ostringstream out;
    out << "time " << t << " s is outside the simulated response ["
        << (time_s.empty() ? 0.0 : time_s.front()) << ", " << (time_s.empty() ? 0.0 : time_s.back()) << "] s";
    throw InputError(out.str());
  }
  const auto hi = std::lower_bound(time_s.begin(), time_s.end(), t);
  const auto k = static_cast<std::size_t>(hi - time_s.begin());
  if (time_s[k] == t || k == 0) return q_per_m_uC_per_kg_per_eV[k];
  const double w = (t - time_s[k - 1]) / (time_s[k] - time_s[k - 1]);
  return (1.0 - w) * q_per_m_uC_per_kg_per_eV[k - 1] + w * q_per_m_uC_per_kg_per_eV[k];
}

Prediction LinearResponseModel::Predict(double work_function_difference_eV, const Measurement& condition) const {
  const auto it = responses_.find(BedCondition::Of(condition));
  if (it == responses_.end()) {
    std::ostringstream out;
    out << "line " << condition.line << ": no simulated response for mass_loading_g "
        << condition.mass_loading_g;
    throw InputError(out.str());
  }
  const double per_eV = it->second.At(condition.time_s);
  return {work_function_difference_eV * per_eV, per_eV};
}

}  // namespace tribo::calibration
