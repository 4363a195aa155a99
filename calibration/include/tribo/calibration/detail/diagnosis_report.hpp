// The diagnosis in words: numbers and ranges as text, the mismatch's
// location, the verdict's headline and reasoning, and diagnosis.txt.
#pragma once

#include <string>
#include <vector>

#include "tribo/calibration/detail/diagnosis_layout.hpp"
#include "tribo/calibration/detail/diagnosis_verdict.hpp"
#include "tribo/calibration/diagnosis.hpp"

namespace tribo::calibration::detail {

// v with `digits` significant digits (std::ostream's default format).
std::string Num(double v, int digits = 3);
// "Birge ratio 1.58, 95 % interval 1.32-1.86".
std::string SigmaScaleText(const SigmaScale& scale);
// The distinct values of v, ascending, comma separated, then the unit.
std::string RangeText(std::vector<double> v, const std::string& unit);

// The mismatch in words, from the significant cells (|z| > 3) of the map;
// "" when there is none.
std::string LocationText(const Layout& L, const std::vector<ResidualCell>& map);

// What a mechanism does to q/m(t), from its registry entry
// (MechanismSpec::signature); the keyword itself for one it does not know.
std::string SignatureOf(const std::string& keyword);

// A fit's mechanism parameters and its Delta phi per humidity, in words
// (DescribeParameters, DescribeDeltaPhi).
std::string ParameterText(const CandidateFit& fit);
std::string DeltaPhiText(const CandidateFit& fit);

// report.headline, report.reasoning and report.distinguishing_measurement
// for the verdict DecideVerdict reached, resting on candidate `attempt`. The
// reasoning leaves the location out: diagnosis.txt gives it once, on its own line.
void ExplainVerdict(const Layout& L, const Detection& detection, int attempt, const DiagnosisOptions& options,
                    DiagnosisReport& report);

// The lines of diagnosis.txt for a finished report of the table `source`.
std::vector<std::string> ReportLines(const std::string& source, const DiagnosisReport& report,
                                     const Detection& detection, const DiagnosisOptions& options);

}  // namespace tribo::calibration::detail
