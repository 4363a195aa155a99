// Which mechanisms a table could not have revealed: each probed at a typical
// setting against the baseline's predictions, Delta phi refitted.
#pragma once

#include "tribo/calibration/detail/diagnosis_layout.hpp"
#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"

namespace tribo::calibration::detail {

// Appends to report.undetectable (and _reason) every mechanism of the
// registry whose effect at its typical setting (the registry's defaults;
// MechanismParameter::typical_fraction_of_largest_reading where given)
// moves the baseline's predictions by chi^2 below 9 after Delta phi is
// refitted. Needs report.baseline.
void ListUndetectable(const Layout& L, const ReducedChargingModel& model, DiagnosisReport& report);

}  // namespace tribo::calibration::detail
