// The diagnosis's decision (detail/diagnosis_verdict.hpp): detection, the
// pairs, parsimony among equally good candidates, and the verdict's name.
#include "tribo/calibration/detail/diagnosis_verdict.hpp"

#include "tribo/calibration/detail/diagnosis_weights.hpp"

#include <algorithm>
#include <string>

namespace tribo::calibration {

namespace detail {

Detection DetectMismatch(const DiagnosisReport& report, std::size_t mechanisms_tried, const DiagnosisOptions& options) {
  Detection d;
  d.mechanisms_tried = mechanisms_tried;
  d.bonferroni = options.lrt_significance / static_cast<double>(std::max<std::size_t>(1, mechanisms_tried));
  d.baseline_fails = report.baseline.p_value < options.significance;
  d.improvement = !report.candidates.empty() &&
                  ImprovementPValue(report.candidates.front(), options) < d.bonferroni &&
                  report.candidates.front().aicc < report.baseline.aicc;
  if (options.sigma_trusted) {
    d.detected = d.baseline_fails || d.improvement;
  } else {
    d.detected = d.improvement || (d.baseline_fails && report.baseline_structured);
    d.sigma_only = d.baseline_fails && !d.detected;
  }
  return d;
}

bool PairsWanted(const Detection& detection, const DiagnosisReport& report, const DiagnosisOptions& options) {
  return options.pairs && detection.detected && !report.candidates.empty() &&
         report.candidates.front().p_value < options.pairs_below_p_value;
}

int DecideVerdict(const Detection& detection, const DiagnosisOptions& options,
                  const std::function<bool(const CandidateFit&)>& white, DiagnosisReport& report) {
  if (!detection.detected) {
    report.verdict = Verdict::kNoMissingPhysics;
    return -1;
  }
  const CandidateFit& b = report.baseline;
  const double best_aicc = report.candidates.front().aicc;
  int chosen = 0;
  for (std::size_t k = 0; k < report.candidates.size(); ++k) {
    const auto& c = report.candidates[k];
    if (c.aicc - best_aicc >= options.ambiguity_aicc) break;
    if (c.mechanisms.size() < report.candidates[static_cast<std::size_t>(chosen)].mechanisms.size())
      chosen = static_cast<int>(k);
  }
  const CandidateFit& c = report.candidates[static_cast<std::size_t>(chosen)];
  const bool fits = c.p_value >= options.acceptable_p_value ||
                    (!options.sigma_trusted && c.reduced_chi2() <= options.max_sigma_scale * options.max_sigma_scale &&
                     white && white(c));
  const bool acceptable = fits && c.aicc <= b.aicc - options.explained_margin_aicc;
  if (!acceptable) {
    report.verdict = Verdict::kNotExplained;
    return chosen;
  }
  report.verdict = Verdict::kExplained;
  report.chosen = chosen;
  for (std::size_t k = 0; k < report.candidates.size(); ++k) {
    const auto& o = report.candidates[k];
    if (static_cast<int>(k) == chosen || o.aicc - c.aicc >= options.ambiguity_aicc) continue;
    // A pair that holds the chosen mechanism adds to it, it does not replace it.
    const bool holds_chosen = std::all_of(c.mechanisms.begin(), c.mechanisms.end(), [&](const std::string& k) {
      return std::find(o.mechanisms.begin(), o.mechanisms.end(), k) != o.mechanisms.end();
    });
    if (holds_chosen && o.mechanisms.size() > c.mechanisms.size()) continue;
    report.equally_good.push_back(static_cast<int>(k));
  }
  return chosen;
}

}  // namespace detail

const char* VerdictName(Verdict verdict) {
  switch (verdict) {
    case Verdict::kNoMissingPhysics: return "no missing physics detected";
    case Verdict::kExplained: return "explained";
    case Verdict::kNotExplained: return "mismatch located, not explained by the library";
  }
  return "";
}

}  // namespace tribo::calibration
