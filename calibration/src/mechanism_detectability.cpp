// Which mechanisms a table could not have revealed
// (detail/mechanism_detectability.hpp).
#include "tribo/calibration/detail/mechanism_detectability.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "tribo/calibration/detail/candidate_fit.hpp"
#include "tribo/calibration/detail/diagnosis_candidate.hpp"
#include "tribo/calibration/detail/diagnosis_report.hpp"
#include "tribo/dem/charge_mechanisms.hpp"

namespace tribo::calibration::detail {

namespace {

// chi^2 of candidate c's predictions at u (its closed-form parameter at q0)
// against `target`, Delta phi refitted per humidity to the target.
double EffectAgainst(const Candidate& c, const Layout& L, std::span<const double> u, double q0,
                     const std::vector<double>& target) {
  const int closed = c.closed_form_free();
  const auto B = c.Evaluate(u);
  std::vector<double> p;
  if (c.linear()) {
    std::vector<double> coef(c.linear_size());
    for (std::size_t h = 0; h < L.rh.size(); ++h) {
      double num = 0.0, den = 0.0;
      for (std::size_t i = 0; i < L.n(); ++i) {
        if (static_cast<std::size_t>(L.h[i]) != h || !L.active[i]) continue;
        const double w = 1.0 / (L.sigma[i] * L.sigma[i]);
        const double extra = closed >= 0 ? q0 * B.b[i] : 0.0;
        num += w * B.a[i] * (target[i] - extra);
        den += w * B.a[i] * B.a[i];
      }
      coef[h] = den > 0.0 ? num / den : 0.0;
    }
    if (closed >= 0) coef[L.rh.size()] = q0;
    p = c.Predict(B, coef);
  } else {
    std::vector<double> num(L.rh.size(), 0.0), den(L.rh.size(), 0.0);
    for (std::size_t i = 0; i < L.n(); ++i) {
      if (!L.active[i]) continue;
      const double w = 1.0 / (L.sigma[i] * L.sigma[i]);
      num[static_cast<std::size_t>(L.h[i])] += w * B.a[i] * target[i];
      den[static_cast<std::size_t>(L.h[i])] += w * B.a[i] * B.a[i];
    }
    p = B.a;
    for (std::size_t i = 0; i < L.n(); ++i) {
      const auto h = static_cast<std::size_t>(L.h[i]);
      p[i] *= den[h] > 0.0 ? num[h] / den[h] : 1.0;
    }
  }
  double effect = 0.0;
  for (std::size_t i = 0; i < L.n(); ++i) {
    if (!L.active[i]) continue;
    const double d = (p[i] - target[i]) / L.sigma[i];
    effect += d * d;
  }
  return effect;
}

// The largest |reading|, signed: the scale of a typical initial charge.
double Largest(const Layout& L) {
  double largest = 0.0;
  for (const double y : L.y)
    if (std::abs(y) > std::abs(largest)) largest = y;
  return largest;
}

// A parameter's typical setting in natural units: a fraction of the largest
// reading where the registry gives one, else its default.
double Typical(const dem::MechanismParameter& par, double largest) {
  return par.typical_fraction_of_largest_reading != 0.0 ? par.typical_fraction_of_largest_reading * largest
                                                        : par.default_value;
}

// Sets the slots of c's mechanism `m` to their typical settings; returns the
// setting in words ("time_constant_s 1000").
std::string SetTypical(const Candidate& c, int m, double largest, std::vector<double>& u) {
  std::string setting;
  const dem::MechanismSpec& spec = c.spec(m);
  for (std::size_t s = 0; s < c.slots().size(); ++s) {
    const auto& slot = c.slots()[s];
    if (slot.free < 0) continue;
    const Free& f = c.frees()[slot.free];
    if (f.mechanism != m) continue;
    const dem::MechanismParameter& par = spec.parameters[static_cast<std::size_t>(f.index)];
    if (par.typical_fraction_of_largest_reading != 0.0)
      u[s] = f.log_scale ? std::log10(Typical(par, largest)) : Typical(par, largest);
    if (slot.h <= 0)
      setting += (setting.empty() ? "" : ", ") + par.name + " " + Num(f.log_scale ? std::pow(10.0, u[s]) : u[s]);
  }
  return setting;
}

}  // namespace

void ListUndetectable(const Layout& L, const ReducedChargingModel& model, DiagnosisReport& report) {
  const std::vector<double>& phi0 = report.baseline.delta_phi_eV;
  const double largest = Largest(L);
  for (const auto& spec : dem::MechanismRegistry()) {
    const Candidate c(L, model, {spec.keyword});
    std::vector<double> u = c.Start(phi0);
    const std::string setting = SetTypical(c, 0, largest, u);
    const int closed = c.closed_form_free();
    const double q0 =
        closed >= 0 ? Typical(spec.parameters[static_cast<std::size_t>(c.frees()[closed].index)], largest) : 0.0;
    // The probe's q/m against the baseline's, Delta phi refitted to the baseline's predictions.
    const double effect = EffectAgainst(c, L, u, q0, report.baseline.predicted_uC_per_kg);
    if (effect < 9.0) {
      report.undetectable.push_back(spec.keyword);
      report.undetectable_reason.push_back("at " + (setting.empty() ? std::string("its only setting") : setting) +
                                           " it moves the readings by chi^2 " + Num(effect, 2) +
                                           " after Delta phi is refitted (below 9, a 3-sigma change)");
    }
  }
}

void ListMaskedByChosen(const Layout& L, const ReducedChargingModel& model, DiagnosisReport& report) {
  if (report.chosen < 0) return;
  const CandidateFit& chosen = report.candidates[static_cast<std::size_t>(report.chosen)];
  const double largest = Largest(L);
  for (const auto& spec : dem::MechanismRegistry()) {
    const std::string& k = spec.keyword;
    if (std::find(chosen.mechanisms.begin(), chosen.mechanisms.end(), k) != chosen.mechanisms.end()) continue;
    // Masked only where the baseline would show it.
    if (std::find(report.undetectable.begin(), report.undetectable.end(), k) != report.undetectable.end()) continue;
    if (!std::all_of(chosen.mechanisms.begin(), chosen.mechanisms.end(),
                     [&](const std::string& c) { return CanBePaired(c, k); }))
      continue;
    std::vector<std::string> keywords = chosen.mechanisms;
    keywords.push_back(k);
    const Candidate c(L, model, keywords);
    const int m = static_cast<int>(keywords.size()) - 1;
    // The chosen mechanisms and Delta phi at the chosen fit, the probe at the registry's defaults.
    std::vector<double> u = c.Start(chosen.delta_phi_eV);
    const std::vector<double> fitted = StartFromSingles(c, {&chosen}, chosen);
    for (std::size_t s = 0; s < u.size(); ++s) {
      const auto& slot = c.slots()[s];
      if (slot.free < 0 || c.frees()[slot.free].mechanism != m) u[s] = fitted[s];
    }
    const std::string setting = SetTypical(c, m, largest, u);
    // The closed-form parameter: the probe's typical one, or the chosen model's value.
    double q0 = 0.0;
    if (const int closed = c.closed_form_free(); closed >= 0) {
      const Free& f = c.frees()[closed];
      q0 = f.mechanism == m ? Typical(c.spec(m).parameters[static_cast<std::size_t>(f.index)], largest)
                            : chosen.values.at(0).at(static_cast<std::size_t>(f.mechanism)).at(static_cast<std::size_t>(f.index));
    }
    const double effect = EffectAgainst(c, L, u, q0, chosen.predicted_uC_per_kg);
    if (effect < 9.0) {
      report.masked.push_back(k);
      report.masked_reason.push_back("at " + (setting.empty() ? std::string("its only setting") : setting) +
                                     " it would show against the baseline, but added to " + chosen.name +
                                     " at its fitted values it moves the readings by chi^2 " + Num(effect, 2) +
                                     " after Delta phi is refitted: it could hide under " + chosen.name +
                                     ", whose parameters would then absorb it");
    }
  }
}

}  // namespace tribo::calibration::detail
