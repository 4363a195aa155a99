// The held-out validation and its arithmetic (holdout_validation.hpp).
#include "tribo/calibration/holdout_validation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "tribo/calibration/model_variance.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

bool SameMassLoading(double a, double b) { return std::abs(a - b) <= 1e-9 * std::max(1.0, std::abs(b)); }

namespace {

bool IsHeldOut(const std::vector<double>& holdout_mass_g, double m) {
  return std::any_of(holdout_mass_g.begin(), holdout_mass_g.end(), [&](double h) { return SameMassLoading(m, h); });
}

}  // namespace

void CheckHoldout(const ExperimentTable& table, const std::vector<double>& holdout_mass_g,
                  const std::string& table_path) {
  const auto masses = table.MassLoadings();
  if (holdout_mass_g.empty()) throw ConfigError("validate: give at least one --holdout-mass");
  for (const double h : holdout_mass_g) {
    if (std::none_of(masses.begin(), masses.end(), [&](double m) { return SameMassLoading(m, h); })) {
      std::string list;
      for (const double m : masses) list += (list.empty() ? "" : ", ") + RoundTripText(m);
      throw ConfigError("--holdout-mass " + RoundTripText(h) + ": not a mass loading of " + table_path +
                        " (it has " + list + ")");
    }
  }
  for (const double rh : table.RelativeHumidities()) {
    const auto rows = table.AtHumidity(rh);
    if (std::all_of(rows.begin(), rows.end(),
                    [&](const Measurement& m) { return IsHeldOut(holdout_mass_g, m.mass_loading_g); }))
      throw ConfigError("--holdout-mass: at rh_percent " + RoundTripText(rh) + " every reading of " + table_path +
                        " is held out, so nothing is left to fit Delta phi there");
  }
}

HoldoutValidation ValidateHeldOut(const ExperimentTable& table, const std::vector<double>& holdout_mass_g,
                                  const ForwardModel& model,
                                  const std::map<BedCondition, ChargingResponse>& variance) {
  HoldoutValidation out;
  double total_sq = 0.0;
  int total_n = 0;
  for (const double rh : table.RelativeHumidities()) {
    std::vector<Measurement> fit_rows, held;
    for (const auto& m : table.AtHumidity(rh))
      (IsHeldOut(holdout_mass_g, m.mass_loading_g) ? held : fit_rows).push_back(m);
    const WorkFunctionFit fit = FitWithModelVariance(fit_rows, model, variance);
    ++out.humidities;
    std::map<double, std::vector<double>> errors;  // per held-out mass: (predicted - measured) / sigma
    std::map<double, double> squares;               // per held-out mass: sum of (predicted - measured)^2
    for (const auto& m : held) {
      const double predicted = model.Predict(fit.work_function_difference_eV, m).q_per_m_uC_per_kg;
      const double e = predicted - m.q_per_m_uC_per_kg;
      errors[m.mass_loading_g].push_back(e / m.sigma_uC_per_kg);
      squares[m.mass_loading_g] += e * e;
      out.readings.push_back({m.line, rh, m.mass_loading_g, m.time_s, m.q_per_m_uC_per_kg, predicted,
                              m.sigma_uC_per_kg, e, e / m.sigma_uC_per_kg});
    }
    for (const auto& [mass, normalized] : errors) {
      double nsq = 0.0, nmax = 0.0;
      for (const double z : normalized) {
        nsq += z * z;
        nmax = std::max(nmax, std::abs(z));
      }
      const double sq = squares[mass];
      const auto n = static_cast<double>(normalized.size());
      total_sq += sq;
      total_n += static_cast<int>(normalized.size());
      out.conditions.push_back({rh, mass, static_cast<int>(normalized.size()), fit.num_points,
                                fit.work_function_difference_eV, fit.standard_error_eV, std::sqrt(sq / n),
                                std::sqrt(nsq / n), nmax});
    }
  }
  out.rms_error_uC_per_kg = total_n > 0 ? std::sqrt(total_sq / total_n) : std::numeric_limits<double>::quiet_NaN();
  return out;
}

}  // namespace tribo::calibration
