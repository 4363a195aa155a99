// Which mechanisms a table could not have revealed
// (detail/mechanism_detectability.hpp).
#include "tribo/calibration/detail/mechanism_detectability.hpp"

#include <cmath>
#include <string>
#include <vector>

#include "tribo/calibration/detail/diagnosis_candidate.hpp"
#include "tribo/calibration/detail/diagnosis_report.hpp"
#include "tribo/dem/charge_mechanisms.hpp"

namespace tribo::calibration::detail {

void ListUndetectable(const Layout& L, const ReducedChargingModel& model, DiagnosisReport& report) {
  const std::vector<double>& phi0 = report.baseline.delta_phi_eV;
  double largest = 0.0;
  for (const double y : L.y)
    if (std::abs(y) > std::abs(largest)) largest = y;
  // A parameter's typical setting in natural units: a fraction of the
  // largest reading where the registry gives one, else its default.
  auto typical = [&](const dem::MechanismParameter& par) {
    return par.typical_fraction_of_largest_reading != 0.0 ? par.typical_fraction_of_largest_reading * largest
                                                          : par.default_value;
  };
  for (const auto& spec : dem::MechanismRegistry()) {
    const Candidate c(L, model, {spec.keyword});
    std::vector<double> u = c.Start(phi0);
    for (std::size_t s = 0; s < c.slots().size(); ++s) {
      const auto& slot = c.slots()[s];
      if (slot.free < 0) continue;
      const Free& f = c.frees()[slot.free];
      const dem::MechanismParameter& par = spec.parameters[static_cast<std::size_t>(f.index)];
      if (par.typical_fraction_of_largest_reading != 0.0) u[s] = f.log_scale ? std::log10(typical(par)) : typical(par);
    }
    const int closed = c.closed_form_free();
    const double q0 =
        closed >= 0 ? typical(spec.parameters[static_cast<std::size_t>(c.frees()[closed].index)]) : 0.0;
    // The probe's q/m against the baseline's, Delta phi refitted to the baseline's predictions.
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
          num += w * B.a[i] * (report.baseline.predicted_uC_per_kg[i] - extra);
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
        num[static_cast<std::size_t>(L.h[i])] += w * B.a[i] * report.baseline.predicted_uC_per_kg[i];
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
      const double d = (p[i] - report.baseline.predicted_uC_per_kg[i]) / L.sigma[i];
      effect += d * d;
    }
    if (effect < 9.0) {
      std::string setting;
      for (std::size_t s = 0; s < c.slots().size(); ++s) {
        const auto& slot = c.slots()[s];
        if (slot.free < 0 || (slot.h > 0)) continue;
        const Free& f = c.frees()[slot.free];
        setting += (setting.empty() ? "" : ", ") + spec.parameters[static_cast<std::size_t>(f.index)].name + " " +
                   Num(f.log_scale ? std::pow(10.0, u[s]) : u[s]);
      }
      report.undetectable.push_back(spec.keyword);
      report.undetectable_reason.push_back("at " + (setting.empty() ? std::string("its only setting") : setting) +
                                           " it moves the readings by chi^2 " + Num(effect, 2) +
                                           " after Delta phi is refitted (below 9, a 3-sigma change)");
    }
  }
}

}  // namespace tribo::calibration::detail
