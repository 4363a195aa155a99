// The diagnosis's entry points (diagnosis.hpp): Diagnose, which fits the
// baseline and every candidate and reaches the verdict, and the refits of
// the DEM correction. The pieces live in the files of detail/.
#include "tribo/calibration/diagnosis.hpp"

#include <omp.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>

#include "tribo/calibration/detail/candidate_fit.hpp"
#include "tribo/calibration/detail/diagnosis_candidate.hpp"
#include "tribo/calibration/detail/diagnosis_layout.hpp"
#include "tribo/calibration/detail/diagnosis_report.hpp"
#include "tribo/calibration/detail/diagnosis_verdict.hpp"
#include "tribo/calibration/detail/diagnosis_weights.hpp"
#include "tribo/calibration/detail/mechanics_fit.hpp"
#include "tribo/calibration/detail/mechanism_detectability.hpp"
#include "tribo/calibration/detail/residual_map.hpp"
#include "tribo/calibration/text.hpp"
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
  const ReadingWeights w = detail::WeighReadings(table, options);
  const Layout L = detail::LayoutWithCorrection(table, correction_uC_per_kg, w.sigma_uC_per_kg, w.weighed);
  Candidate c(L, model, fit.mechanisms);
  c.SetOffset(correction_uC_per_kg);
  const Solution sol =
      detail::FitCandidate(c, L, baseline.delta_phi_eV, L.active, {detail::StartFromSingles(c, {&fit}, fit)});
  CandidateFit out = detail::DescribeFit(c, L, sol);
  if (options.held_out) out.held_out_rms_sigma = detail::HeldOutError(c, L, sol);
  detail::ProfileRanges(c, sol, L, out);
  detail::Score(out, &baseline, w);
  return out;
}

void ErrorsFromDemSensitivities(const ExperimentTable& table, const ReducedChargingModel& model,
                                const std::vector<double>& correction_uC_per_kg,
                                const std::vector<DemSensitivity>& sensitivities, CandidateFit& fit,
                                const DiagnosisOptions& options) {
  QuietCeresLog();
  const ThreadCount threads(options.threads);
  const ReadingWeights w = detail::WeighReadings(table, options);
  const Layout L = detail::LayoutWithCorrection(table, correction_uC_per_kg, w.sigma_uC_per_kg, w.weighed);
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
  out.p_value = fit.p_value;
  out.lrt_p_value = fit.lrt_p_value;
  out.f_p_value = fit.f_p_value;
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

namespace {

// f(item) for every item, in the items' order, on the OpenMP threads (one
// item each at a time; the replays inside then run on that thread alone);
// a single item runs alone, its replays on every thread.
template <class T, class F>
auto MapOnThreads(const std::vector<T>& items, F&& f) {
  std::vector<std::decay_t<decltype(f(items.front()))>> out(items.size());
  detail::ForEachOnThreads(items.size(), items.size() > 1, [&](std::size_t k) { out[k] = f(items[k]); });
  return out;
}

// sqrt(chi^2 / dof) of a fit, 1 without degrees of freedom.
double BirgeRatio(const CandidateFit& f) {
  return f.readings > f.fitted ? std::sqrt(f.chi2 / (f.readings - f.fitted)) : 1.0;
}

// One diagnosis of the table with its readings weighed by `w`: the fits, the
// residuals' structure and the verdict; the lines are written by the caller
// once it knows what was set aside.
struct Pass {
  DiagnosisReport report;
  detail::Detection detection;
};

Pass DiagnoseWeighed(const ExperimentTable& table, const ReducedChargingModel& model, const DiagnosisOptions& options,
                     const ReadingWeights& w) {
  const Layout L = detail::MakeLayout(table, w.sigma_uC_per_kg, w.weighed);
  const std::vector<char>& all = L.active;
  Pass pass;
  DiagnosisReport& report = pass.report;
  report.weights = w;
  report.sigma_trusted = options.sigma_trusted;

  // The candidates: every mechanism of the registry alone, then the best paired with each other.
  std::vector<std::vector<std::string>> singles;
  for (const auto& spec : dem::MechanismRegistry())
    if (options.mechanisms.empty() ||
        std::find(options.mechanisms.begin(), options.mechanisms.end(), spec.keyword) != options.mechanisms.end())
      singles.push_back({spec.keyword});
  const int total = 1 + static_cast<int>(singles.size() + options.mechanics.size()) +
                    (options.pairs ? static_cast<int>(singles.size()) - 1 : 0);
  int done = 0;
  std::mutex ticking;  // the fits below run on several threads
  auto tick = [&](const std::string& what) {
    const std::lock_guard<std::mutex> lock(ticking);
    ++done;
    if (options.progress) options.progress(done, total, what);
  };

  const Candidate base(L, model, {});
  const Solution base_sol = detail::FitCandidate(base, L, {}, all);
  report.baseline = detail::DescribeFit(base, L, base_sol);
  if (options.held_out) report.baseline.held_out_rms_sigma = detail::HeldOutError(base, L, base_sol);
  detail::Score(report.baseline, nullptr, w);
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
    detail::Score(fit, &report.baseline, w);
    tick(fit.name);
    return fit;
  };
  for (CandidateFit& fit : MapOnThreads(singles, fit_one)) report.candidates.push_back(std::move(fit));
  // The bed's mechanics: each constant refitted on its grid of responses.
  std::vector<detail::MechanicsCandidate> mechanics;
  mechanics.reserve(options.mechanics.size());
  for (const MechanicsGrid& g : options.mechanics) {
    mechanics.emplace_back(L, model, g);
    CandidateFit fit = detail::FitMechanics(mechanics.back(), L, all, &w);
    detail::Score(fit, &report.baseline, w);
    tick(fit.name);
    report.candidates.push_back(std::move(fit));
  }
  auto mechanics_of = [&](const CandidateFit& fit) -> const detail::MechanicsCandidate* {
    for (const auto& m : mechanics)
      if (fit.kind == "mechanics" && m.grid().keyword == fit.name) return &m;
    return nullptr;
  };
  auto by_aicc = [](const CandidateFit& a, const CandidateFit& b) { return a.aicc < b.aicc; };
  std::sort(report.candidates.begin(), report.candidates.end(), by_aicc);

  // What the baseline's residuals say.
  report.residual_map = detail::ResidualMap(L, report.baseline.predicted_uC_per_kg);
  report.structure = detail::StructureTests(L, report.baseline.predicted_uC_per_kg);
  {
    const double birge = BirgeRatio(report.baseline);
    report.baseline_structured = detail::Structured(report.structure, options) ||
                                 detail::CellsDepart(report.residual_map, birge, options) ||
                                 birge > options.max_sigma_scale;
  }

  // Detection rests on the single mechanisms.
  pass.detection = detail::DetectMismatch(report, singles.size() + mechanics.size(), options);
  const detail::Detection& detection = pass.detection;
  // Pairs are of charge mechanisms: the best one with each of the others.
  report.pairs_tried = detail::PairsWanted(detection, report, options) && report.candidates.front().kind == "charging";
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
    std::vector<std::vector<std::string>> pairs;
    for (std::size_t k = 1; k < report.candidates.size(); ++k) {
      if (report.candidates[k].kind != "charging") continue;
      const std::string& other = report.candidates[k].mechanisms[0];
      if (!detail::CanBePaired(first, other))
        tick("(two " + dem::FindMechanism(first)->exclusive_group + "s: not paired)");
      else
        pairs.push_back({first, other});
    }
    for (CandidateFit& fit : MapOnThreads(pairs, fit_one)) report.candidates.push_back(std::move(fit));
    std::sort(report.candidates.begin(), report.candidates.end(), by_aicc);
  }
  if (detection.detected) report.location = detail::LocationText(L, report.residual_map);


  // Which mechanisms this table could not have revealed.
  detail::ListUndetectable(L, model, report);

  // The verdict (a candidate that misfits may still explain the table when
  // the sigma scale is free and its residuals carry no structure); the
  // chosen model's profile ranges (from its candidate rebuilt at the fitted
  // values) before the reasoning quotes them.
  auto white = [&](const CandidateFit& c) {
    const double birge = BirgeRatio(c);
    return !detail::Structured(detail::StructureTests(L, c.predicted_uC_per_kg), options) &&
           !detail::CellsDepart(detail::ResidualMap(L, c.predicted_uC_per_kg), birge, options);
  };
  report.attempt = detail::DecideVerdict(detection, options, white, report);
  // The held-out error of the best candidates by AICc, the one the verdict
  // rests on and those as good, each from its own optimum.
  if (options.held_out) {
    std::vector<std::size_t> which;
    for (std::size_t k = 0; k < report.candidates.size(); ++k) {
      const bool named = static_cast<int>(k) == report.attempt ||
                         std::find(report.equally_good.begin(), report.equally_good.end(), static_cast<int>(k)) !=
                             report.equally_good.end();
      if (named || options.held_out_candidates < 0 || k < static_cast<std::size_t>(options.held_out_candidates))
        which.push_back(k);
    }
    const std::vector<double> errors = MapOnThreads(which, [&](std::size_t k) {
      const CandidateFit& fit = report.candidates[k];
      if (const detail::MechanicsCandidate* m = mechanics_of(fit)) return detail::MechanicsHeldOutError(*m, L);
      const Candidate c(L, model, fit.mechanisms);
      return detail::HeldOutError(c, L, detail::SolutionOf(c, L, fit));
    });
    for (std::size_t j = 0; j < which.size(); ++j) report.candidates[which[j]].held_out_rms_sigma = errors[j];
  }
  // (A mechanics candidate's profile ranges come with its fit.)
  if (report.verdict == Verdict::kExplained &&
      report.candidates[static_cast<std::size_t>(report.chosen)].kind == "charging") {
    CandidateFit& fit = report.candidates[static_cast<std::size_t>(report.chosen)];
    const Candidate cand(L, model, fit.mechanisms);
    detail::ProfileRanges(cand, detail::SolutionOf(cand, L, fit), L, fit);
    detail::ListMaskedByChosen(L, model, report);
  }
  const CandidateFit& rests_on =
      report.attempt >= 0 ? report.candidates[static_cast<std::size_t>(report.attempt)] : report.baseline;
  if (rests_on.readings > rests_on.fitted)
    report.sigma_scale = EstimateSigmaScale(rests_on.chi2, rests_on.readings - rests_on.fitted);
  detail::ExplainVerdict(L, detection, report.attempt, options, report);
  return pass;
}

}  // namespace

DiagnosisReport Diagnose(const ExperimentTable& table, const ReducedChargingModel& model, const DiagnosisOptions& options) {
  QuietCeresLog();
  const ThreadCount threads(options.threads);
  CheckMechanismKeywords(options.mechanisms, "diagnosis: mechanisms");
  {
    const Layout L = detail::MakeLayout(table);
    for (const auto& c : L.conditions)
      if (!model.records().count(c)) throw InputError("diagnosis: the reduced model has no record of the bed of " + c.Describe());
  }
  // The packings' scatter joins sigma before anything is judged by it.
  auto weigh = [&](const std::vector<char>& weighed) {
    ReadingWeights w = detail::WeighReadings(table, options, weighed);
    if (!options.weights) detail::AddPackingScatter(detail::MakeLayout(table, w.sigma_uC_per_kg, w.weighed), model, w);
    return w;
  };
  const ReadingWeights w = weigh({});
  Pass pass = DiagnoseWeighed(table, model, options, w);
  if (!options.weights) {
    // Bad readings: those too far from the model the verdict rests on to
    // belong to the noise are set aside and the table diagnosed again, so
    // that one reading cannot pass for physics (nor bend a parameter).
    const DiagnosisReport& first = pass.report;
    const Layout L = detail::MakeLayout(table, w.sigma_uC_per_kg, w.weighed);
    // Under the baseline first: a candidate may bend to absorb a bad
    // reading and leave its neighbour off instead.
    detail::BadReadingSearch search = detail::SearchBadReadings(table, L, first.baseline.predicted_uC_per_kg, options);
    if ((search.found.empty() || !search.why_not.empty()) && first.attempt >= 0) {
      detail::BadReadingSearch other = detail::SearchBadReadings(
          table, L, first.candidates[static_cast<std::size_t>(first.attempt)].predicted_uC_per_kg, options);
      if (!other.found.empty() || search.found.empty()) search = std::move(other);
    }
    std::vector<BadReadingEntry> bad = std::move(search.found);
    const std::string& why_not = search.why_not;
    if (!bad.empty() && (options.keep_all || !why_not.empty())) {
      pass.report.bad_readings_kept = std::move(bad);
      pass.report.bad_readings_note = options.keep_all ? "kept in (--keep-all)" : "not set aside: " + why_not;
    } else if (!bad.empty()) {
      std::vector<char> weighed = w.weighed;
      for (const BadReadingEntry& b : bad) weighed[b.row] = 0;
      const std::string with_every = first.headline;
      pass = DiagnoseWeighed(table, model, options, weigh(weighed));
      pass.report.bad_readings = std::move(bad);
      pass.report.with_every_reading = with_every;
    }
  }
  DiagnosisReport& report = pass.report;
  if (report.weights.realizations < 2) {
    std::vector<double> relative;
    for (std::size_t i = 0; i < table.rows.size(); ++i)
      if (table.rows[i].q_per_m_uC_per_kg != 0.0)
        relative.push_back((i < report.weights.sigma_uC_per_kg.size() ? report.weights.sigma_uC_per_kg[i]
                                                                         : table.rows[i].sigma_uC_per_kg) /
                           std::abs(table.rows[i].q_per_m_uC_per_kg));
    std::sort(relative.begin(), relative.end());
    if (!relative.empty() && relative[relative.size() / 2] < options.packing_warning_relative_sigma)
      report.packing_warning =
          "the readings' sigma are a median " + RoundTripText(std::round(1000.0 * relative[relative.size() / 2]) / 10.0) +
          " % of |q/m|, within a few times the scatter between packings (0.6 % RMS on the calibration bed), which "
          "one packing per condition cannot measure: diagnose with --realizations 3 to put it in sigma";
  }
  report.lines = detail::ReportLines(table.source, report, pass.detection, options);
  return report;
}

}  // namespace tribo::calibration
