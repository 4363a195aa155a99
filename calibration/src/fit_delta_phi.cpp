// Delta phi per humidity and the curve choice as one call (fit_delta_phi.hpp).
#include "tribo/calibration/fit_delta_phi.hpp"

#include "tribo/calibration/model_variance.hpp"
#include "tribo/calibration/text.hpp"

namespace tribo::calibration {

DeltaPhiFit FitDeltaPhi(const ExperimentTable& table, const ForwardModel& model,
                        const std::map<BedCondition, ChargingResponse>& variance) {
  DeltaPhiFit out;
  for (const double rh : table.RelativeHumidities()) {
    WorkFunctionFit f = FitWithModelVariance(table.AtHumidity(rh), model, variance);
    f.rh_percent = rh;
    out.fits.push_back(std::move(f));
  }
  const auto points = HumidityPoints(out.fits);
  if (out.fits.size() >= 2) out.curves = FitHumidityCurves(points);
  for (const auto& f : out.fits)
    if (!f.converged)
      out.warnings.push_back("Delta phi at rh_percent " + RoundTripText(f.rh_percent) +
                             (f.at_bound ? " reached the search bound (+-20 eV): check the table's units and signs"
                                         : " did not converge") +
                             "; it is left out of the curves");
  // The curve to use (ChooseCurve): the fewest parameters that pass their
  // goodness-of-fit test, then BIC; the monotone curve, with a warning, when
  // no form passes.
  out.choice = ChooseCurve(out.curves, points);
  if (out.choice && out.choice->no_form_passes) {
    out.curves.push_back(out.choice->curve);
    out.warnings.push_back(out.choice->reason);
  }
  return out;
}

}  // namespace tribo::calibration
