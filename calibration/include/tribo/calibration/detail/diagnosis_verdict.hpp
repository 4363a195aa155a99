// The diagnosis's decision: whether the baseline misses physics, whether to
// try pairs, and which candidate (if any) explains the table.
#pragma once

#include <cstddef>

#include "tribo/calibration/diagnosis.hpp"

namespace tribo::calibration::detail {

// Whether a mismatch is detected, from the single mechanisms alone: the
// baseline's chi^2, or the best likelihood-ratio test (Bonferroni over the
// singles tried) with an AICc below the baseline's.
struct Detection {
  bool detected = false;
  double bonferroni = 0.0;            // the likelihood-ratio level after Bonferroni
  std::size_t mechanisms_tried = 0;   // single mechanisms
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
// when none fits), -1 when nothing is detected.
int DecideVerdict(const Detection& detection, const DiagnosisOptions& options, DiagnosisReport& report);

}  // namespace tribo::calibration::detail
