// The fit of a calibration as one call (DESIGN.md sec. 1, "Fit"): Delta phi at
// each humidity of the table (with the model variance of the realizations),
// then the Delta phi(RH) curve forms ranked by AICc and the curve to use
// (ChooseCurve).
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/forward_model.hpp"
#include "tribo/calibration/humidity_curve_fit.hpp"
#include "tribo/calibration/work_function_fit.hpp"

namespace tribo::calibration {

struct DeltaPhiFit {
  std::vector<WorkFunctionFit> fits;     // one per humidity, ascending
  // The closed forms ranked by AICc (none for fewer than two humidities),
  // then the monotone curve when no form passes its goodness-of-fit test.
  std::vector<CurveFit> curves;
  std::optional<CurveChoice> choice;     // the curve to use (ChooseCurve)
  // Said to the user: a humidity that did not converge (it is left out of
  // the curves), and why the monotone curve is used.
  std::vector<std::string> warnings;
};

// Never changes `model`. `variance`: the model variance per bed condition
// (MeanAndVariance; empty for one realization).
DeltaPhiFit FitDeltaPhi(const ExperimentTable& table, const ForwardModel& model,
                        const std::map<BedCondition, ChargingResponse>& variance);

}  // namespace tribo::calibration
