// Experiment tables made by the full simulator with seeded noise
// (synthetic_table.hpp).
#include "tribo/calibration/synthetic_table.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <random>
#include <sstream>

#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

std::string Text(double value) { return RoundTripText(value); }

// Whether a list holds a value twice (a table with duplicated conditions).
bool HasDuplicates(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return std::adjacent_find(v.begin(), v.end()) != v.end();
}

}  // namespace

std::string SyntheticTableOptions::Validate() const {
  if (rh_percent.empty() || mass_loading_g.empty() || time_s.empty())
    return "give at least one humidity, one mass loading and one time";
  for (double v : rh_percent)
    if (!(v >= 0.0 && v <= 100.0)) return "every humidity must be in [0, 100] %; got " + Text(v);
  for (double v : mass_loading_g)
    if (!(v > 0.0) || !std::isfinite(v)) return "every mass loading must be > 0 g; got " + Text(v);
  for (double v : time_s)
    if (!(v > 0.0) || !std::isfinite(v)) return "every time must be > 0 s; got " + Text(v);
  if (!(relative_noise >= 0.0) || !std::isfinite(relative_noise))
    return "the relative noise must be >= 0; got " + Text(relative_noise);
  if (!(noise_floor_uC_per_kg > 0.0) || !std::isfinite(noise_floor_uC_per_kg))
    return "the noise floor must be > 0 uC/kg; got " + Text(noise_floor_uC_per_kg);
  if (HasDuplicates(rh_percent) || HasDuplicates(mass_loading_g) || HasDuplicates(time_s))
    return "a humidity, mass loading or time is given twice (the table would hold duplicated conditions)";
  return "";
}

SyntheticTable SynthesizeTable(const DemBed& bed, const dem::HumidityCurve& truth, const SyntheticTableOptions& options,
                               const RunGroup& group,
                               const std::function<void(int, int, std::int64_t, std::int64_t)>& progress,
                               const SyntheticRunCache& runs, int* from_cache) {
  if (const std::string m = options.Validate(); !m.empty()) throw ConfigError(m);
  for (double rh : options.rh_percent)
    if (!truth.Covers(rh))
      throw ConfigError("humidity " + Text(rh) + " % is outside the true curve's range [" +
                        Text(truth.min_rh_percent()) + ", " + Text(truth.max_rh_percent()) + "] %");
  for (double rh : options.rh_percent)  // all checked first
    for (double m : options.mass_loading_g) PlanResponseRun(bed, BedCondition{m, 0.0, 0.0}, rh);
  SyntheticTable out;
  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  const double longest = *std::max_element(options.time_s.begin(), options.time_s.end());
  std::vector<double> times = options.time_s;
  std::sort(times.begin(), times.end());
  const std::size_t masses = options.mass_loading_g.size();
  const int count = static_cast<int>(options.rh_percent.size() * masses);
  // Run k is (rh k / masses, mass k % masses).
  // Each run travels as [from_cache, packed curve].
  const auto shared = group.Share(static_cast<std::size_t>(count), [&](std::size_t k) {
    const double phi = truth.Evaluate(options.rh_percent[k / masses]);
    const BedCondition condition{options.mass_loading_g[k % masses], 0.0, 0.0};
    const double rh = options.rh_percent[k / masses];
    // With mechanisms the run depends on the humidity, not only on Delta phi.
    const std::string key = runs.key_base + "\n" + condition.Describe() + "\nwork_function_difference_eV " +
                            RoundTripText(phi) + (bed.mechanisms.empty() ? "" : "\nrh_percent " + RoundTripText(rh));
    // Held as ChargingResponse, read as the fit reads its responses (At), here holding q/m itself.
    std::optional<ChargingResponse> curve = runs.cache ? runs.cache->Load(key) : std::nullopt;
    const bool cached = curve && curve->Covers(longest);
    if (!cached) {
      ChargeSeries series = SimulateChargeSeries(bed, condition, phi, longest, rh, [&](std::int64_t done, std::int64_t total) {
        if (progress) progress(static_cast<int>(k) + 1, count, done, total);
      });
      curve = ChargingResponse{std::move(series.time_s), std::move(series.q_per_m_uC_per_kg)};
      if (runs.cache) runs.cache->Store(key, *curve);
    }
    std::vector<double> packed{cached ? 1.0 : 0.0};
    const std::vector<double> p = curve->Packed();
    packed.insert(packed.end(), p.begin(), p.end());
    return packed;
  });
  if (from_cache) *from_cache = 0;
  for (const auto& p : shared)
    if (from_cache && p[0] != 0.0) ++*from_cache;
  int line = 0;  // the row number (the reader sets file lines when the table is read back)
  for (std::size_t r = 0; r < options.rh_percent.size(); ++r) {
    const double rh = options.rh_percent[r];
    out.true_rh_percent.push_back(rh);
    out.true_work_function_difference_eV.push_back(truth.Evaluate(rh));
    for (std::size_t j = 0; j < masses; ++j) {
      const ChargingResponse series = ChargingResponse::Unpacked(shared[r * masses + j].data() + 1);
      for (const double t : times) {
        Measurement m;
        m.rh_percent = rh;
        m.mass_loading_g = options.mass_loading_g[j];
        m.time_s = t;
        const double clean = series.At(t);
        m.sigma_uC_per_kg = std::max(options.relative_noise * std::abs(clean), options.noise_floor_uC_per_kg);
        m.q_per_m_uC_per_kg = clean + m.sigma_uC_per_kg * normal(rng);
        m.line = ++line;
        out.table.rows.push_back(m);
      }
    }
  }
  return out;
}

std::string FormatExperimentTable(const ExperimentTable& table) {
  std::ostringstream out;
  for (const auto& c : table.comments) out << "# " << c << "\n";
  out << "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n";
  for (const auto& m : table.rows)
    out << Text(m.rh_percent) << "," << Text(m.mass_loading_g) << "," << Text(m.time_s) << ","
        << Text(m.q_per_m_uC_per_kg) << "," << Text(m.sigma_uC_per_kg) << "\n";
  return out.str();
}

}  // namespace tribo::calibration
