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

// Appends to report.masked (and _reason) every mechanism that the baseline
// would show at its typical setting (not in report.undetectable) but that,
// added to the chosen model at its fitted values, moves the chosen model's
// predictions by chi^2 below 9 after Delta phi is refitted: a mechanism that
// could hide under the chosen one (leakage under a binding breakdown cap),
// whose parameters would then be biased. Needs report.chosen >= 0 and
// ListUndetectable done.
void ListMaskedByChosen(const Layout& L, const ReducedChargingModel& model, DiagnosisReport& report);

}  // namespace tribo::calibration::detail
