// The fidelity check against the coupled DEM (fidelity_check.hpp).
#include "tribo/calibration/fidelity_check.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

std::string FidelityOptions::Validate() const {
  if (threshold_rms_sigma > 0.0 && std::isfinite(threshold_rms_sigma)) return "";
  return "threshold_rms_sigma must be finite and > 0; got " + RoundTripText(threshold_rms_sigma);
}

FidelityCheck CompareWithDem(std::vector<FidelityReading> readings, const FidelityOptions& options) {
  if (const std::string m = options.Validate(); !m.empty()) throw ConfigError("fidelity check: " + m);
  FidelityCheck check;
  double sum2 = 0.0;
  for (FidelityReading& r : readings) {
    r.difference_sigma = (r.model_uC_per_kg - r.dem_uC_per_kg) / r.sigma_uC_per_kg;
    sum2 += r.difference_sigma * r.difference_sigma;
    check.max_abs_sigma = std::max(check.max_abs_sigma, std::abs(r.difference_sigma));
  }
  if (!readings.empty()) check.rms_sigma = std::sqrt(sum2 / static_cast<double>(readings.size()));
  check.threshold_rms_sigma = options.threshold_rms_sigma;
  check.flagged = check.rms_sigma > options.threshold_rms_sigma;
  check.readings = std::move(readings);
  return check;
}

FidelityCheck CheckFitFidelity(const CalibrationInputs& in, const std::vector<WorkFunctionFit>& fits,
                               const ForwardModel& model, int realizations, Progress& progress,
                               const FidelityOptions& options) {
  if (const std::string m = options.Validate(); !m.empty()) throw ConfigError("fidelity check: " + m);  // before any run
  std::vector<FidelityReading> readings;
  for (const WorkFunctionFit& f : fits) {
    if (!f.converged) continue;
    std::map<BedCondition, double> longest;
    const auto rows = in.table.AtHumidity(f.rh_percent);
    for (const auto& m : rows) longest[BedCondition::Of(m)] = std::max(longest[BedCondition::Of(m)], m.time_s);
    for (const auto& [condition, until] : longest) {
      std::vector<ChargeSeries> runs;
      for (int r = 0; r < realizations; ++r) {
        DemBed bed = in.bed;
        bed.insertion.seed += static_cast<std::uint64_t>(r);
        runs.push_back(WithProgress(progress, "fidelity: RH " + RoundTripText(f.rh_percent) + " %, " +
                                                  condition.Describe(), [&](const auto& on_steps) {
          return SimulateChargeSeries(bed, condition, f.work_function_difference_eV, until, std::nullopt, on_steps);
        }));
      }
      for (const auto& m : rows) {
        if (BedCondition::Of(m) < condition || condition < BedCondition::Of(m)) continue;
        double dem = 0.0;
        for (const auto& run : runs) dem += ChargingResponse{run.time_s, run.q_per_m_uC_per_kg}.At(m.time_s);
        dem /= static_cast<double>(runs.size());
        const double predicted = model.Predict(f.work_function_difference_eV, m).q_per_m_uC_per_kg;
        readings.push_back({f.rh_percent, m.mass_loading_g, m.time_s, predicted, dem, m.sigma_uC_per_kg, 0.0});
      }
    }
  }
  return CompareWithDem(std::move(readings), options);
}

}  // namespace tribo::calibration
