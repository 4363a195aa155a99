// The diagnosis's entry points (diagnosis.hpp): Diagnose, which fits the
// baseline and every candidate and reaches the verdict, and the refits of
// the DEM correction. The pieces live in the files of detail/.
#include "tribo/calibration/diagnosis.hpp"

#include <omp.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <map>

#include "tribo/calibration/detail/candidate_fit.hpp"
#include "tribo/calibration/detail/diagnosis_candidate.hpp"
#include "tribo/calibration/detail/diagnosis_layout.hpp"
#include "tribo/calibration/detail/diagnosis_report.hpp"
#include "tribo/calibration/detail/diagnosis_verdict.hpp"
#include "tribo/calibration/detail/mechanism_detectability.hpp"
#include "tribo/calibration/detail/residual_map.hpp"
#include "tribo/calibration/work_function_fit.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

namespace {

using detail::Candidate;
using detail::Layout;
using detail::Solution;

// Sets OpenMP's thread count for a diagnosis and restores it on the way
// out (also when a fit throws).
class ThreadCount {
 public:
  explicit ThreadCount(int threads) : saved_(omp_get_max_threads()), set_(threads > 0) {
    if (set_) omp_set_num_threads(threads);
  }
  ~ThreadCount() {
    if (set_) omp_set_num_threads(saved_);
  }
  ThreadCount(const ThreadCount&) = delete;
  ThreadCount& operator=(const ThreadCount&) = delete;

 private:
  int saved_;
  bool set_;
};

}  // namespace

void CheckMechanismKeywords(const std::vector<std::string>& keywords, const std::string& what) {
  for (const std::string& k : keywords)
    if (!dem::FindMechanism(k)) {
      std::string known;
      for (const auto& spec : dem::MechanismRegistry()) known += (known.empty() ? "" : ", ") + spec.keyword;
      throw ConfigError(what + ": no mechanism '" + k + "'; the library has " + known);
    }
}

std::string DescribeParameters(const CandidateFit& fit) { return detail::ParameterText(fit); }
std::string DescribeDeltaPhi(const CandidateFit& fit) { return detail::DeltaPhiText(fit); }

CandidateFit RefitWithCorrection(const ExperimentTable& table, const ReducedChargingModel& model,
                                 const CandidateFit& fit, const CandidateFit& baseline,
                                 const std::vector<double>& correction_uC_per_kg, const DiagnosisOptions& options) {
  QuietCeresLog();
  const ThreadCount threads(options.threads);
  const Layout L = detail::LayoutWithCorrection(table, correction_uC_per_kg);
  const std::vector<char> all(L.n(), 1);
  Candidate c(L, model, fit.mechanisms);
  c.SetOffset(correction_uC_per_kg);
  const Solution sol = detail::FitCandidate(c, L, baseline.delta_phi_eV, all, {detail::StartFromSingles(c, {&fit}, fit)});
  CandidateFit out = detail::DescribeFit(c, L, sol);
  if (options.held_out) out.held_out_rms_sigma = detail::HeldOutError(c, L, sol);
  detail::ProfileRanges(c, sol, L.n(), out);
  out.lrt_p_value = detail::LikelihoodRatioPValue(out, baseline);
  return out;
}

void ErrorsFromDemSensitivities(const ExperimentTable& table, const ReducedChargingModel& model,
                                const std::vector<double>& correction_uC_per_kg,
                                const std::vector<DemSensitivity>& sensitivities, CandidateFit& fit,
                                const DiagnosisOptions& options) {
  QuietCeresLog();
  const ThreadCount threads(options.threads);
  const Layout L = detail::LayoutWithCorrection(table, correction_uC_per_kg);
  Candidate c(L, model, fit.mechanisms);
  c.SetOffset(correction_uC_per_kg);
  const Solution sol = detail::SolutionOf(c, L, fit);
  // The slot of each parameter: fit.parameters follows the mechanism slots.
  std::vector<std::size_t> slot_of;
  for (std::size_t s = 0; s < c.slots().size(); ++s)
    if (c.slots()[s].free >= 0) slot_of.push_back(s);
  std::map<std::size_t, Eigen::VectorXd> columns;
  for (const DemSensitivity& d : sensitivities) {
    if (d.parameter < fit.parameters.size() && fit.parameters[d.parameter].closed_form) continue;  // its column is exact
    if (d.parameter >= slot_of.size() || d.shifted_uC_per_kg.size() != L.n() || d.at_fit_uC_per_kg.size() != L.n() ||
        !(std::abs(d.step) > 0.0))
      throw InputError("diagnosis: a DEM sensitivity needs a fitted parameter, a step and one value per reading");
    Eigen::VectorXd col(static_cast<Eigen::Index>(L.n()));
    for (std::size_t i = 0; i < L.n(); ++i)
      col(static_cast<Eigen::Index>(i)) = (d.shifted_uC_per_kg[i] - d.at_fit_uC_per_kg[i]) / d.step / L.sigma[i];
    columns[slot_of[d.parameter]] = col;
  }
  CandidateFit out = detail::DescribeFit(c, L, sol, columns);
  for (std::size_t k = 0; k < fit.parameters.size() && k < out.parameters.size(); ++k) {
    const FittedParameter& old = fit.parameters[k];
    FittedParameter& now = out.parameters[k];
    now.range_2se_lower = old.range_2se_lower;
    now.range_2se_upper = old.range_2se_upper;
    now.range_open_lower = old.range_open_lower;
    now.range_open_upper = old.range_open_upper;
    if (!std::isfinite(old.standard_error) || !std::isfinite(now.standard_error) || !std::isfinite(old.range_2se_lower))
      continue;
    // The profile's half-widths scaled by the ratio of errors, in the fit's coordinate.
    const double r = now.standard_error / old.standard_error;
    auto to_u = [&](double v) { return now.log_scale ? std::log10(v) : v; };
    auto from_u = [&](double u) { return now.log_scale ? std::pow(10.0, u) : u; };
    const double centre = to_u(now.value);
    if (!old.range_open_lower) now.range_2se_lower = from_u(centre - r * (centre - to_u(old.range_2se_lower)));
    if (!old.range_open_upper) now.range_2se_upper = from_u(centre + r * (to_u(old.range_2se_upper) - centre));
  }
  out.held_out_rms_sigma = fit.held_out_rms_sigma;
  out.lrt_p_value = fit.lrt_p_value;
  out.errors_from_dem = true;
  fit = std::move(out);
}

std::vector<dem::MechanismSetting> CandidateFit::SettingsAt(std::size_t humidity) const {
  std::vector<dem::MechanismSetting> out;
  for (std::size_t m = 0; m < mechanisms.size(); ++m) {
    dem::MechanismSetting s;
    s.keyword = mechanisms[m];
    for (const double v : values.at(humidity).at(m)) s.parameters.push_back(dem::HumidityDependent::Constant(v));
    out.push_back(std::move(s));
  }
  return out;
}

DiagnosisReport Diagnose(const ExperimentTable& table, const ReducedChargingModel& model, const DiagnosisOptions& options) {
  QuietCeresLog();
  const ThreadCount threads(options.threads);
  CheckMechanismKeywords(options.mechanisms, "diagnosis: mechanisms");
  const Layout L = detail::MakeLayout(table);
  for (const auto& c : L.conditions)
    if (!model.records().count(c)) throw InputError("diagnosis: the reduced model has no record of the bed of " + c.Describe());
  const std::vector<char> all(L.n(), 1);
  DiagnosisReport report;

  // The candidates: every mechanism of the registry alone, then the best paired with each other.
  std::vector<std::vector<std::string>> singles;
  for (const auto& spec : dem::MechanismRegistry())
    if (options.mechanisms.empty() ||
        std::find(options.mechanisms.begin(), options.mechanisms.end(), spec.keyword) != options.mechanisms.end())
      singles.push_back({spec.keyword});
  const int total = 1 + static_cast<int>(singles.size()) + (options.pairs ? static_cast<int>(singles.size()) - 1 : 0);
  int done = 0;
  auto tick = [&](const std::string& what) {
    ++done;
    if (options.progress) options.progress(done, total, what);
  };

  const Candidate base(L, model, {});
  const Solution base_sol = detail::FitCandidate(base, L, {}, all);
  report.baseline = detail::DescribeFit(base, L, base_sol);
  if (options.held_out) report.baseline.held_out_rms_sigma = detail::HeldOutError(base, L, base_sol);
  tick("baseline");
  const std::vector<double>& phi0 = report.baseline.delta_phi_eV;

  // Pairs start from the fits of their two mechanisms alone.
  auto fit_one = [&](const std::vector<std::string>& keywords) {
    const Candidate c(L, model, keywords);
    std::vector<std::vector<double>> starts;
    if (keywords.size() > 1) {
      std::vector<const CandidateFit*> parts;
      for (const auto& k : keywords)
        for (const auto& single : report.candidates)
          if (single.mechanisms.size() == 1 && single.mechanisms[0] == k) parts.push_back(&single);
      for (const CandidateFit* p : parts) starts.push_back(detail::StartFromSingles(c, parts, *p));
    }
    const Solution sol = detail::FitCandidate(c, L, phi0, all, starts);
    CandidateFit fit = detail::DescribeFit(c, L, sol);
    if (options.held_out) fit.held_out_rms_sigma = detail::HeldOutError(c, L, sol);
    fit.lrt_p_value = detail::LikelihoodRatioPValue(fit, report.baseline);
    tick(fit.name);
    return fit;
  };
  for (const auto& k : singles) report.candidates.push_back(fit_one(k));
  auto by_aicc = [](const CandidateFit& a, const CandidateFit& b) { return a.aicc < b.aicc; };
  std::sort(report.candidates.begin(), report.candidates.end(), by_aicc);
  // Detection rests on the single mechanisms.
  const detail::Detection detection = detail::DetectMismatch(report, singles.size(), options);
  report.pairs_tried = detail::PairsWanted(detection, report, options);
  if (!report.pairs_tried) {
    done = total;
    if (options.progress) options.progress(done, total, "");
  }
  if (report.pairs_tried) {
    // The best single mechanism with each of the others (forward selection:
    // a second mechanism need not help alone, as a leakage hidden behind an
    // initial charge); two of one exclusive group (two area laws replace the
    // same area) are not paired.
    const std::string first = report.candidates.front().mechanisms[0];
    std::vector<std::string> others;
    for (std::size_t k = 1; k < report.candidates.size(); ++k) others.push_back(report.candidates[k].mechanisms[0]);
    for (const std::string& other : others) {
      if (!detail::CanBePaired(first, other)) {
        tick("(two " + dem::FindMechanism(first)->exclusive_group + "s: not paired)");
        continue;
      }
      report.candidates.push_back(fit_one({first, other}));
    }
    std::sort(report.candidates.begin(), report.candidates.end(), by_aicc);
  }

  // What the baseline's residuals say.
  report.residual_map = detail::ResidualMap(L, report.baseline.predicted_uC_per_kg);
  report.structure = detail::StructureTests(L, report.baseline.predicted_uC_per_kg);
  report.location = detail::LocationText(L, report.residual_map);

  // Which mechanisms this table could not have revealed.
  detail::ListUndetectable(L, model, report);

  // The verdict; the chosen model's profile ranges (from its candidate
  // rebuilt at the fitted values) before the reasoning quotes them.
  const int attempt = detail::DecideVerdict(detection, options, report);
  if (report.verdict == Verdict::kExplained) {
    CandidateFit& fit = report.candidates[static_cast<std::size_t>(report.chosen)];
    const Candidate cand(L, model, fit.mechanisms);
    detail::ProfileRanges(cand, detail::SolutionOf(cand, L, fit), L.n(), fit);
  }
  detail::ExplainVerdict(L, detection, attempt, options, report);
  report.lines = detail::ReportLines(table.source, report, detection, options);
  return report;
}

}  // namespace tribo::calibration
