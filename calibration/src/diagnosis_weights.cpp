// The diagnosis's error model (detail/diagnosis_weights.hpp): the readings'
// sigma and set-asides, the scores under them, residual structure and bad
// readings.
#include "tribo/calibration/detail/diagnosis_weights.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include "tribo/calibration/model_variance.hpp"
#include "tribo/calibration/statistics.hpp"

namespace tribo::calibration {

std::size_t ReadingWeights::set_aside() const {
  return static_cast<std::size_t>(std::count(weighed.begin(), weighed.end(), 0));
}

namespace detail {

ReadingWeights WeighReadings(const ExperimentTable& table, const DiagnosisOptions& options,
                             const std::vector<char>& weighed) {
  if (options.weights) return *options.weights;
  ReadingWeights w;
  w.weighed = weighed.size() == table.rows.size() ? weighed : std::vector<char>(table.rows.size(), 1);
  for (const Measurement& m : table.rows) w.sigma_uC_per_kg.push_back(m.sigma_uC_per_kg);
  const bool replicates =
      !table.rows.empty() &&
      std::all_of(table.rows.begin(), table.rows.end(), [](const Measurement& m) { return m.readings >= 2; });
  if (!options.pool_replicates || !replicates) return w;
  // A pooled row carries the standard error of its mean: s^2 = sigma^2 k.
  std::vector<ReplicateGroup> groups;
  for (std::size_t i = 0; i < table.rows.size(); ++i) {
    const Measurement& m = table.rows[i];
    if (w.weighed[i])
      groups.push_back({m.q_per_m_uC_per_kg, m.sigma_uC_per_kg * m.sigma_uC_per_kg * m.readings, m.readings});
  }
  const PooledVariance law = FitPooledVariance(groups);
  for (std::size_t i = 0; i < table.rows.size(); ++i)
    w.sigma_uC_per_kg[i] = law.SigmaOfMean(table.rows[i].q_per_m_uC_per_kg, table.rows[i].readings);
  w.pooled = law;
  return w;
}

void AddPackingScatter(const Layout& L, const ReducedChargingModel& model, ReadingWeights& weights) {
  // q/m per eV of each realization (baseline replays at 1 eV), their mean and variance per condition.
  std::map<BedCondition, std::vector<ChargingResponse>> runs;
  std::size_t most = 1;
  for (const BedCondition& c : L.conditions) {
    const auto it = model.records().find(c);
    if (it == model.records().end() || it->second.size() < 2) continue;
    most = std::max(most, it->second.size());
    for (const auto& record : it->second)
      runs[c].push_back(ReplayCharging(*record, 1.0, dem::ChargeMechanisms{}).AsResponse());
  }
  weights.realizations = static_cast<int>(most);
  if (most < 2) return;
  std::map<BedCondition, ChargingResponse> mean, variance;
  MeanAndVariance(runs, mean, variance);
  // The baseline's Delta phi per humidity on the mean response, weighed by the quoted sigma.
  std::vector<double> num(L.rh.size(), 0.0), den(L.rh.size(), 0.0);
  for (std::size_t i = 0; i < L.n(); ++i) {
    const auto m = mean.find(L.conditions[static_cast<std::size_t>(L.c[i])]);
    if (!L.active[i] || m == mean.end()) continue;
    const double a = m->second.At(L.time[i]), w = 1.0 / (L.sigma[i] * L.sigma[i]);
    num[static_cast<std::size_t>(L.h[i])] += w * a * L.y[i];
    den[static_cast<std::size_t>(L.h[i])] += w * a * a;
  }
  // The deviations' correlation between two of a condition's times: their
  // mean product over pairs of times, over their mean square.
  double products = 0.0, squares = 0.0, pairs = 0.0, count = 0.0;
  for (std::size_t c = 0; c < L.conditions.size(); ++c) {
    const auto it = runs.find(L.conditions[c]);
    if (it == runs.end()) continue;
    const ChargingResponse& m = mean.at(L.conditions[c]);
    const ChargingResponse& v = variance.at(L.conditions[c]);
    const std::vector<double>& times = L.times[c];
    for (const ChargingResponse& run : it->second) {
      std::vector<double> z;
      for (const double t : times) {
        const double sd = std::sqrt(std::max(0.0, v.At(t)));
        z.push_back(sd > 0.0 ? (run.At(t) - m.At(t)) / sd : 0.0);
      }
      for (std::size_t a = 0; a < z.size(); ++a) {
        squares += z[a] * z[a];
        count += 1.0;
        for (std::size_t b = a + 1; b < z.size(); ++b) {
          products += z[a] * z[b];
          pairs += 1.0;
        }
      }
    }
  }
  if (pairs > 0.0 && squares > 0.0)
    weights.packing_series_correlation = std::clamp((products / pairs) / (squares / count), 0.0, 0.95);
  weights.packing_sigma_uC_per_kg.assign(L.n(), 0.0);
  for (std::size_t i = 0; i < L.n(); ++i) {
    const auto v = variance.find(L.conditions[static_cast<std::size_t>(L.c[i])]);
    if (v == variance.end()) continue;
    const auto h = static_cast<std::size_t>(L.h[i]);
    const double phi = den[h] > 0.0 ? num[h] / den[h] : 0.0;
    const double s = std::abs(phi) * std::sqrt(std::max(0.0, v->second.At(L.time[i])));
    weights.packing_sigma_uC_per_kg[i] = s;
    weights.sigma_uC_per_kg[i] = std::hypot(weights.sigma_uC_per_kg[i], s);
  }
}

void Score(CandidateFit& fit, const CandidateFit* baseline, const ReadingWeights& weights) {
  const int dof = fit.readings - fit.fitted;
  fit.p_value = weights.pooled ? weights.pooled->GoodnessOfFitPValue(fit.chi2, dof) : ChiSquareSurvival(fit.chi2, dof);
  if (!baseline) {
    fit.lrt_p_value = fit.f_p_value = 1.0;
    return;
  }
  const double dchi2 = baseline->chi2 - fit.chi2;
  const int nominal = std::max(fit.nominal_fitted, fit.fitted), nominal_base = std::max(baseline->nominal_fitted, baseline->fitted);
  const double dk = std::max(1, nominal - nominal_base);
  if (!(dchi2 > 0.0))
    fit.lrt_p_value = 1.0;
  else if (weights.pooled && weights.pooled->dof > 0)
    fit.lrt_p_value = FSurvival(dchi2 / dk, dk, weights.pooled->dof);
  else
    fit.lrt_p_value = ChiSquareSurvival(dchi2, dk);
  // The nominal counts: a parameter on a bound still counts (its test is
  // then conservative); one degree of freedom at least.
  fit.f_p_value = ScaleFreeImprovementPValue(baseline->chi2, nominal_base, fit.chi2,
                                             nominal_base + static_cast<int>(dk), fit.readings);
  if (std::isnan(fit.f_p_value)) fit.f_p_value = 1.0;
}

double ImprovementPValue(const CandidateFit& fit, const DiagnosisOptions& options) {
  return options.sigma_trusted ? fit.lrt_p_value : fit.f_p_value;
}

bool Structured(const std::vector<StructureTest>& tests, const DiagnosisOptions& options) {
  const double level = options.structure_significance / static_cast<double>(std::max<std::size_t>(1, tests.size()));
  return std::any_of(tests.begin(), tests.end(), [&](const StructureTest& t) { return t.p_value < level; });
}

bool CellsDepart(const std::vector<ResidualCell>& cells, double scale, const DiagnosisOptions& options) {
  if (cells.empty()) return false;
  const double limit =
      NormalUpperQuantile(0.5 * options.structure_significance / static_cast<double>(cells.size()));
  const double s = std::max(1.0, scale);
  return std::any_of(cells.begin(), cells.end(), [&](const ResidualCell& c) { return std::abs(c.z) / s > limit; });
}

BadReadingSearch SearchBadReadings(const ExperimentTable& table, const Layout& L, const std::vector<double>& predicted,
                                   const DiagnosisOptions& options) {
  BadReadingSearch out;
  std::vector<std::size_t> index;
  std::vector<double> z;
  for (std::size_t i = 0; i < L.n(); ++i)
    if (L.active[i]) {
      index.push_back(i);
      z.push_back((predicted[i] - L.y[i]) / L.sigma[i]);
    }
  if (z.size() < 4) return out;
  double scale = 1.0;
  if (!options.sigma_trusted) {
    std::vector<double> a(z.size());
    for (std::size_t k = 0; k < z.size(); ++k) a[k] = std::abs(z[k]);
    std::nth_element(a.begin(), a.begin() + static_cast<std::ptrdiff_t>(a.size() / 2), a.end());
    scale = std::max(1.4826 * a[a.size() / 2], 1e-3);
  }
  std::vector<double> all_z(L.n(), 0.0);
  for (std::size_t k = 0; k < z.size(); ++k) all_z[index[k]] = z[k] /= scale;
  for (const BadReading& b : FindBadReadings(z, options.bad_reading_significance)) {
    const std::size_t i = index[b.index];
    const Measurement& m = table.rows[i];
    out.found.push_back({i, m.line, m.rh_percent, m.mass_loading_g, m.time_s, m.q_per_m_uC_per_kg, predicted[i], b.z});
  }
  if (out.found.empty()) return out;
  const std::size_t allowed = std::max<std::size_t>(1, L.weighed() / 25);
  if (out.found.size() > allowed) {
    out.why_not = std::to_string(out.found.size()) + " readings beyond the threshold, more than the " +
                  std::to_string(allowed) + " a table of " + std::to_string(L.weighed()) +
                  " readings may set aside: a departure, not bad readings";
    return out;
  }
  for (const BadReadingEntry& e : out.found) {
    const std::size_t i = e.row;
    for (std::size_t j = 0; j < L.n(); ++j) {
      if (j == i || !L.active[j] || L.c[j] != L.c[i] || L.h[j] != L.h[i] || std::abs(L.t[j] - L.t[i]) != 1) continue;
      if (std::abs(all_z[i]) - std::abs(all_z[j]) < 3.0 || (all_z[j] * all_z[i] > 0.0 && std::abs(all_z[j]) > 0.5 * std::abs(all_z[i]))) {
        out.why_not = "the reading at line " + std::to_string(e.line) +
                      " has a neighbour in time in its series nearly as far off: a departure with a shape, not a "
                      "bad reading";
        return out;
      }
    }
  }
  return out;
}

}  // namespace detail
}  // namespace tribo::calibration
