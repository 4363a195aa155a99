// Bed conditions, charging responses and the linear-response forward model
// (forward_model.hpp).
#include "tribo/calibration/forward_model.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

std::string BedCondition::Describe() const {
  std::string s = "mass_loading_g " + RoundTripText(mass_loading_g);
  if (frequency_hz > 0.0) s += ", frequency_hz " + RoundTripText(frequency_hz);
  if (amplitude_mm > 0.0) s += ", amplitude_mm " + RoundTripText(amplitude_mm);
  return s;
}

bool ChargingResponse::Covers(double t) const {
  return !time_s.empty() && t >= time_s.front() && t <= time_s.back() + 1e-9 * std::abs(time_s.back());
}

std::vector<double> ChargingResponse::Packed() const {
  std::vector<double> p{static_cast<double>(time_s.size())};
  p.insert(p.end(), time_s.begin(), time_s.end());
  p.insert(p.end(), q_per_m_uC_per_kg_per_eV.begin(), q_per_m_uC_per_kg_per_eV.end());
  return p;
}

ChargingResponse ChargingResponse::Unpacked(const double* packed) {
  const auto n = static_cast<std::ptrdiff_t>(packed[0]);
  return {{packed + 1, packed + 1 + n}, {packed + 1 + n, packed + 1 + 2 * n}};
}

double ChargingResponse::At(double t) const {
  if (!Covers(t)) {
    std::ostringstream out;
    out << "time " << t << " s is outside the simulated response ["
        << (time_s.empty() ? 0.0 : time_s.front()) << ", " << (time_s.empty() ? 0.0 : time_s.back()) << "] s";
    throw InputError(out.str());
  }
  if (t >= time_s.back()) return q_per_m_uC_per_kg_per_eV.back();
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
    out << "line " << condition.line << ": no simulated response for " << BedCondition::Of(condition).Describe();
    throw InputError(out.str());
  }
  const double per_eV = it->second.At(condition.time_s);
  return {work_function_difference_eV * per_eV, per_eV};
}

}  // namespace tribo::calibration
