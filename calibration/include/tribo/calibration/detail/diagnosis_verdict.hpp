// The diagnosis's decision: whether the baseline misses physics, whether to
// try pairs, and which candidate (if any) explains the table.
#pragma once

#include <functional>

#include <cstddef>

#include "tribo/calibration/diagnosis.hpp"

namespace tribo::calibration::detail {

// Whether a mismatch is detected, from the single mechanisms alone. The
// improvement test is the best single's (ImprovementPValue, Bonferroni over
// the singles tried) with an AICc below the baseline's. With trusted sigma,
// the baseline's chi^2 detects too; with the sigma scale free, only when its
// residuals carry structure (report.baseline_structured).
struct Detection {
  bool detected = false;
  double bonferroni = 0.0;            // the improvement test's level after Bonferroni
  std::size_t mechanisms_tried = 0;   // single mechanisms
  bool baseline_fails = false;        // its chi^2 p-value is below options.significance
  bool improvement = false;           // the best single mechanism's improvement passes
  // The baseline misfits, but its residuals carry no structure and no
  // mechanism improves on it (sigma scale free only): the quoted sigma, not
  // the physics, look off.
  bool sigma_only = false;
};

// From the baseline and the single candidates of `report`, ranked by AICc.
Detection DetectMismatch(const DiagnosisReport& report, std::size_t mechanisms_tried, const DiagnosisOptions& options);

// Pairs only where a single mechanism leaves a misfit: when one already
// fits within the uncertainties, a second could only fit the noise.
bool PairsWanted(const Detection& detection, const DiagnosisReport& report, const DiagnosisOptions& options);

// Sets report.verdict, report.chosen and report.equally_good from its
// ranked candidates. Returns the candidate the verdict rests on (among
// those within the AICc margin of the best, the one with the fewest
// mechanisms, then the lowest AICc: the chosen one, or the best attempt
// when none fits), -1 when nothing is detected. A candidate explains the
// table when its AICc is at least options.explained_margin_aicc below the
// baseline's and its chi^2 fits (p >= acceptable_p_value), or, with the
// sigma scale free, when `white` says its residuals carry no structure and
// its Birge ratio is at most options.max_sigma_scale.
int DecideVerdict(const Detection& detection, const DiagnosisOptions& options,
                  const std::function<bool(const CandidateFit&)>& white, DiagnosisReport& report);

}  // namespace tribo::calibration::detail
