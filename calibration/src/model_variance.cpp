// The model variance over realizations and the refit with it (model_variance.hpp).
#include "tribo/calibration/model_variance.hpp"

#include <algorithm>
#include <cmath>

namespace tribo::calibration {

void MeanAndVariance(const std::map<BedCondition, std::vector<ChargingResponse>>& runs,
                     std::map<BedCondition, ChargingResponse>& mean, std::map<BedCondition, ChargingResponse>& variance) {
  for (const auto& [condition, list] : runs) {
    ChargingResponse m = list.front(), v = list.front();
    const std::size_t n = m.time_s.size(), k = list.size();
    for (std::size_t j = 0; j < n; ++j) {
      double sum = 0.0, sum2 = 0.0;
      for (const auto& r : list) {
        const double x = r.At(m.time_s[j]);
        sum += x;
        sum2 += x * x;
      }
      m.q_per_m_uC_per_kg_per_eV[j] = sum / static_cast<double>(k);
      v.q_per_m_uC_per_kg_per_eV[j] =
          k > 1 ? std::max(0.0, (sum2 - sum * sum / static_cast<double>(k)) / static_cast<double>(k - 1)) : 0.0;
    }
    mean.emplace(condition, std::move(m));
    if (k > 1) variance.emplace(condition, std::move(v));
  }
}

std::vector<Measurement> WithModelVariance(std::span<const Measurement> rows, double work_function_difference_eV,
                                           const std::map<BedCondition, ChargingResponse>& variance) {
  std::vector<Measurement> out(rows.begin(), rows.end());
  if (variance.empty()) return out;
  for (Measurement& m : out) {
    const double var = variance.at(BedCondition::Of(m)).At(m.time_s);
    m.sigma_uC_per_kg = std::sqrt(m.sigma_uC_per_kg * m.sigma_uC_per_kg +
                                  work_function_difference_eV * work_function_difference_eV * var);
  }
  return out;
}

WorkFunctionFit FitWithModelVariance(std::span<const Measurement> rows, const ForwardModel& model,
                                     const std::map<BedCondition, ChargingResponse>& variance) {
  WorkFunctionFit fit = FitWorkFunction(rows, model);
  if (variance.empty() || !fit.converged) return fit;
  const std::vector<Measurement> inflated = WithModelVariance(rows, fit.work_function_difference_eV, variance);
  WorkFunctionFit again = FitWorkFunction(inflated, model);
  again.rh_percent = fit.rh_percent;
  return again;
}

}  // namespace tribo::calibration
