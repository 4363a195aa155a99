// The diagnosis's index of a table's readings: humidity, bed condition and
// time of each reading (detail/diagnosis_layout.hpp).
#include "tribo/calibration/detail/diagnosis_layout.hpp"

#include <algorithm>
#include <set>
#include <string>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration::detail {

std::size_t Layout::weighed() const {
  return static_cast<std::size_t>(std::count(active.begin(), active.end(), 1));
}

Layout MakeLayout(const ExperimentTable& table, const std::vector<double>& sigma, const std::vector<char>& active) {
  const std::size_t n = table.rows.size();
  if ((!sigma.empty() && sigma.size() != n) || (!active.empty() && active.size() != n))
    throw InputError("diagnosis: the readings' weights need one value per reading (" + std::to_string(n) + ")");
  Layout L;
  L.rh = table.RelativeHumidities();
  std::set<BedCondition> conditions;
  for (const Measurement& m : table.rows) conditions.insert(BedCondition::Of(m));
  L.conditions.assign(conditions.begin(), conditions.end());
  L.times.resize(L.conditions.size());
  auto index_of = [&](const BedCondition& b) {
    return static_cast<int>(std::lower_bound(L.conditions.begin(), L.conditions.end(), b) - L.conditions.begin());
  };
  for (const Measurement& m : table.rows) L.times[index_of(BedCondition::Of(m))].push_back(m.time_s);
  for (auto& t : L.times) {
    std::sort(t.begin(), t.end());
    t.erase(std::unique(t.begin(), t.end()), t.end());
  }
  for (const Measurement& m : table.rows) {
    const int c = index_of(BedCondition::Of(m));
    L.h.push_back(static_cast<int>(std::lower_bound(L.rh.begin(), L.rh.end(), m.rh_percent) - L.rh.begin()));
    L.c.push_back(c);
    L.t.push_back(static_cast<int>(std::lower_bound(L.times[c].begin(), L.times[c].end(), m.time_s) - L.times[c].begin()));
    L.time.push_back(m.time_s);
    L.y.push_back(m.q_per_m_uC_per_kg);
    L.sigma.push_back(m.sigma_uC_per_kg);
    L.mass.push_back(m.mass_loading_g);
    L.line.push_back(m.line);
  }
  if (!sigma.empty()) L.sigma = sigma;
  L.active = active.empty() ? std::vector<char>(n, 1) : active;
  return L;
}

Layout LayoutWithCorrection(const ExperimentTable& table, const std::vector<double>& correction_uC_per_kg,
                            const std::vector<double>& sigma, const std::vector<char>& active) {
  Layout L = MakeLayout(table, sigma, active);
  if (correction_uC_per_kg.size() != L.n())
    throw InputError("diagnosis: a correction needs one value per reading (" + std::to_string(L.n()) + "), got " +
                     std::to_string(correction_uC_per_kg.size()));
  return L;
}

}  // namespace tribo::calibration::detail
