// The packings' scatter as a model variance: the forward model over K
// realizations (packings) of a bed is their mean, and for K >= 2 the variance
// of q/m over them, at the fitted Delta phi, is added to each reading's
// sigma^2 and Delta phi fitted again.
#pragma once

#include <map>
#include <span>
#include <vector>

#include "tribo/calibration/forward_model.hpp"
#include "tribo/calibration/work_function_fit.hpp"

namespace tribo::calibration {

// The mean and the variance (n - 1) over each condition's realizations, on
// the first realization's samples; `variance` gets no entry for a single one.
void MeanAndVariance(const std::map<BedCondition, std::vector<ChargingResponse>>& runs,
                     std::map<BedCondition, ChargingResponse>& mean, std::map<BedCondition, ChargingResponse>& variance);

// The readings with sigma^2 + (Delta phi)^2 Var(q/m per eV)(t); unchanged
// when `variance` is empty.
std::vector<Measurement> WithModelVariance(std::span<const Measurement> rows, double work_function_difference_eV,
                                           const std::map<BedCondition, ChargingResponse>& variance);

// Delta phi at one humidity; with a model variance, fitted again with it at
// the first estimate (when that converged). The result keeps the first
// fit's rh_percent.
WorkFunctionFit FitWithModelVariance(std::span<const Measurement> rows, const ForwardModel& model,
                                     const std::map<BedCondition, ChargingResponse>& variance);

}  // namespace tribo::calibration
