// The coupled-DEM check and correction of a diagnosis (dem_correction.hpp).
#include "tribo/calibration/dem_correction.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/forward_runs.hpp"
#include "tribo/calibration/mechanics_candidates.hpp"
#include "tribo/calibration/response_cache.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {

void CheckBaselineBed(const dem::BedConfig& config) {
  if (!config.mechanisms.empty())
    throw ConfigError(config.Where("charging." + config.mechanisms.front().keyword) + ": diagnose takes the baseline bed; "
                      "[charging." + config.mechanisms.front().keyword +
                      "] switches a mechanism on (the diagnosis fits every mechanism itself): remove it");
}

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// The largest change of a resolved mechanism parameter or Delta phi from
// one fit to the next, in the newer fit's standard errors (log10 ones for
// log-scale parameters); NaN when nothing is resolved in both.
double LargestMove(const CandidateFit& from, const CandidateFit& to) {
  double most = kNan;
  auto consider = [&](double d) { most = std::isnan(most) ? d : std::max(most, d); };
  for (std::size_t k = 0; k < to.parameters.size() && k < from.parameters.size(); ++k) {
    const auto &a = from.parameters[k], &b = to.parameters[k];
    if (b.log_scale && std::isfinite(b.log10_standard_error) && b.log10_standard_error > 0.0)
      consider(std::abs(std::log10(b.value / a.value)) / b.log10_standard_error);
    else if (!b.log_scale && std::isfinite(b.standard_error) && b.standard_error > 0.0)
      consider(std::abs(b.value - a.value) / b.standard_error);
  }
  for (std::size_t h = 0; h < to.delta_phi_eV.size() && h < from.delta_phi_eV.size(); ++h)
    if (std::isfinite(to.delta_phi_se_eV[h]) && to.delta_phi_se_eV[h] > 0.0)
      consider(std::abs(to.delta_phi_eV[h] - from.delta_phi_eV[h]) / to.delta_phi_se_eV[h]);
  return most;
}

struct DemRuns {
  const CalibrationInputs& in;
  const ResponseCache cache;
  const std::string& build_id;
  Progress& progress;

  // The coupled DEM of `bed` at humidity c.rh_percent[h] and the fit's Delta
  // phi there, for every bed condition the table has at that humidity, each
  // run kept in the cache under `settings` (what, besides the config, makes
  // the bed differ): q/m written into `dem` at those readings.
  void RunHumidity(const CandidateFit& c, std::size_t h, const DemBed& bed, const std::string& settings,
                   std::vector<double>& dem) const {
    const auto& rows = in.table.rows;
    const double rh = c.rh_percent[h];
    std::map<BedCondition, double> longest;
    for (const auto& m : rows)
      if (m.rh_percent == rh) longest[BedCondition::Of(m)] = std::max(longest[BedCondition::Of(m)], m.time_s);
    for (const auto& [condition, until] : longest) {
      const std::string key =
          RunKey("tribocal diagnose fidelity run 1", build_id, bed.simulation.num_threads,
                 condition.Describe() + "\nrh " + RoundTripText(rh) + "\ndelta_phi_eV " +
                     RoundTripText(c.delta_phi_eV[h]) + "\n" + settings,
                 in.config.source_text);
      std::optional<ChargingResponse> run = cache.Load(key);
      if (!run || !run->Covers(until)) {
        const ChargeSeries s = WithProgress(
            progress, "diagnose: coupled DEM, RH " + RoundTripText(rh) + " %, " + condition.Describe(),
            [&](const auto& on_steps) {
              return SimulateChargeSeries(bed, condition, c.delta_phi_eV[h], until, rh, on_steps);
            });
        run = ChargingResponse{s.time_s, s.q_per_m_uC_per_kg};
        cache.Store(key, *run);
      }
      for (std::size_t i = 0; i < rows.size(); ++i) {
        const auto& m = rows[i];
        if (m.rh_percent == rh && !(BedCondition::Of(m) < condition) && !(condition < BedCondition::Of(m)))
          dem[i] = run->At(m.time_s);
      }
    }
  }

  // The coupled DEM at a fit's parameters for every bed condition of the
  // humidities `at` (all when empty): q/m at the table's readings there (NaN
  // at the others).
  std::vector<double> AtFit(const CandidateFit& c, const std::vector<std::size_t>& at = {}) const {
    std::vector<double> dem(in.table.rows.size(), kNan);
    for (std::size_t h = 0; h < c.rh_percent.size(); ++h) {
      if (!at.empty() && std::find(at.begin(), at.end(), h) == at.end()) continue;
      DemBed bed = in.bed;
      bed.mechanisms = c.SettingsAt(h);
      std::string values;
      for (const auto& m : c.values[h])
        for (const double v : m) values.append(" ").append(RoundTripText(v));
      RunHumidity(c, h, bed, "mechanisms " + c.name + values, dem);
    }
    return dem;
  }

  // The coupled DEM with a mechanics candidate's fitted constant (per
  // humidity, or shared; an onset's bridges at the humidities above it) at
  // the fit's Delta phi: q/m at every reading.
  std::vector<double> AtMechanics(const CandidateFit& c) const {
    const MechanicsSpec* spec = FindMechanics(c.name);
    if (!spec) throw InputError("DEM check: no mechanics candidate '" + c.name + "'");
    std::vector<double> dem(in.table.rows.size(), kNan);
    for (std::size_t h = 0; h < c.rh_percent.size(); ++h) {
      const FittedParameter& p = c.parameters.at(spec->per_rh ? h : 0);
      DemBed bed = in.bed;
      // An onset below this humidity bridges it; above, the bed is the config's.
      const bool bridged = spec->onset && p.value < c.rh_percent[h];
      if (!spec->onset || bridged) spec->apply(bed, p.value);
      RunHumidity(c, h, bed, "mechanics " + c.name + " " + RoundTripText(p.value), dem);
    }
    return dem;
  }
};

// The reduced model at `c` against the DEM's `dem` at every reading of c's humidities.
FidelityCheck CandidateFidelity(const ExperimentTable& table, const CandidateFit& c, const std::vector<double>& dem,
                                const std::vector<double>& sigma, const FidelityOptions& options) {
  std::vector<FidelityReading> readings;
  for (std::size_t h = 0; h < c.rh_percent.size(); ++h)
    for (std::size_t i = 0; i < table.rows.size(); ++i) {
      const auto& m = table.rows[i];
      if (m.rh_percent != c.rh_percent[h]) continue;
      readings.push_back({m.rh_percent, m.mass_loading_g, m.time_s, c.predicted_uC_per_kg[i], dem[i],
                          sigma.empty() ? m.sigma_uC_per_kg : sigma[i], 0.0});
    }
  return CompareWithDem(std::move(readings), options);
}

std::string Rounded(double v) { return RoundTripText(std::round(v * 1000.0) / 1000.0); }

// NaN (no reading) is told as -1, as the report has always done.
double RmsOrMinusOne(const FidelityCheck& check) { return check.readings.empty() ? -1.0 : check.rms_sigma; }

}  // namespace

std::string DemCorrectionOptions::Validate() const {
  if (max_rounds < 1) return "max_rounds must be >= 1; got " + std::to_string(max_rounds);
  if (!(largest_move_standard_errors >= 0.0) || !std::isfinite(largest_move_standard_errors))
    return "largest_move_standard_errors must be finite and >= 0; got " + RoundTripText(largest_move_standard_errors);
  return fidelity.Validate();
}

DemCorrection CorrectByDem(const CalibrationInputs& in, const ReducedChargingModel& model,
                           const DiagnosisReport& r, const DiagnosisOptions& diagnosis, Progress& progress,
                           const DemCorrectionOptions& options) {
  if (const std::string m = options.Validate(); !m.empty()) throw ConfigError("DEM correction: " + m);
  const DemRuns dem_runs{in, ResponseCache(options.cache_directory), options.build_id, progress};
  // The refits weigh the readings as the diagnosis did (its sigma, its set-asides).
  DiagnosisOptions weighed = diagnosis;
  weighed.weights = r.weights;
  const std::vector<double>& sigma = r.weights.sigma_uC_per_kg;
  const CandidateFit& chosen = r.candidates[static_cast<std::size_t>(r.chosen)];
  DemCorrection out;
  out.candidate = chosen.name;
  if (chosen.kind == "mechanics") {
    // A mechanics candidate interpolates the coupled DEM's own responses, so
    // there is no reduced model to correct: the check is the DEM at the
    // fitted constant against the interpolation (the grid's scatter, and the
    // packings' when the model has several).
    // That DEM run is one more chaotic trajectory, so it differs from the
    // interpolation by the grid's own scatter at least: the check flags only
    // a difference beyond twice what that scatter predicts.
    const std::vector<double> dem = dem_runs.AtMechanics(chosen);
    out.before = CandidateFidelity(in.table, chosen, dem, sigma, options.fidelity);
    double expected = 0.0;
    int counted = 0;
    for (std::size_t i = 0; i < dem.size() && i < chosen.grid_scatter_uC_per_kg.size(); ++i)
      if (std::isfinite(dem[i])) {
        const double e = std::sqrt(1.5) * chosen.grid_scatter_uC_per_kg[i] / sigma[i];
        expected += e * e;
        ++counted;
      }
    out.expected_rms_sigma = counted > 0 ? std::sqrt(expected / counted) : 0.0;
    out.before.flagged = out.before.flagged && out.before.rms_sigma > 2.0 * out.expected_rms_sigma;
    out.after = out.before;
    out.corrected = chosen;
    const double threshold = options.fidelity.threshold_rms_sigma;
    // An onset's grid is one bridged bed per humidity, not interpolated: it has no scatter estimate.
    const bool has_noise = out.expected_rms_sigma > 0.0;
    const std::string against = has_noise ? "interpolation of its grid" : "grid's responses at the fitted onset's humidities";
    out.lines.push_back("");
    out.lines.push_back(
        "Fidelity check: the coupled DEM at " + out.candidate + "'s fitted values differs from the " + against +
        " by " + Rounded(RmsOrMinusOne(out.after)) + " sigma RMS (" +
        (has_noise ? "the grid's own trajectory noise predicts " + Rounded(out.expected_rms_sigma) + "; " : std::string()) +
        (out.after.flagged ? "above " + std::string(has_noise ? "twice that and above " : "") + RoundTripText(threshold) +
                                 ": the grid does not resolve the constant's effect here)"
                           : "flagged only above " + std::string(has_noise ? "twice that and above " : "") +
                                 RoundTripText(threshold) + ")") +
        "; a mechanics candidate is not corrected (its grid is the coupled DEM's).");
    if (out.after.flagged)
      out.flag = "Fidelity flag: the coupled DEM at " + out.candidate + "'s fitted values differs from the " + against +
                 " by " + Rounded(out.after.rms_sigma) + " sigma RMS" +
                 (has_noise ? ", more than twice the " + Rounded(out.expected_rms_sigma) + " its trajectory noise predicts"
                            : std::string()) +
                 ": the fitted constant is not resolved by the grid.";
    return out;
  }
  // The difference depends on the parameters it was taken at, so it is taken
  // again at the newest parameters while the DEM still differs by more than
  // the threshold or a parameter moved by more than largest_move standard
  // errors in the last refit. The fixed point is where the reduced model's
  // gradient of chi^2 vanishes with the DEM's own residuals: for readings the
  // DEM makes exactly, the DEM's parameters.
  const std::vector<double> dem = dem_runs.AtFit(chosen);
  out.before = CandidateFidelity(in.table, chosen, dem, sigma, options.fidelity);
  std::vector<double> dem_after;
  std::vector<double> correction(dem.size());
  for (std::size_t i = 0; i < dem.size(); ++i) correction[i] = dem[i] - chosen.predicted_uC_per_kg[i];
  CandidateFit corrected = chosen;
  for (int round = 1; round <= options.max_rounds; ++round) {
    CandidateFit next = RefitWithCorrection(in.table, model, corrected, r.baseline, correction, weighed);
    dem_after = dem_runs.AtFit(next);
    out.after = CandidateFidelity(in.table, next, dem_after, sigma, options.fidelity);
    const double moved = LargestMove(corrected, next);
    out.rounds.push_back({round, RmsOrMinusOne(out.after), next.reduced_chi2(), moved});
    // The next correction: the DEM's difference from the reduced model
    // alone (the prediction less the correction it was fitted with).
    for (std::size_t i = 0; i < dem_after.size(); ++i)
      correction[i] = dem_after[i] - (next.predicted_uC_per_kg[i] - correction[i]);
    corrected = std::move(next);
    if (!out.after.flagged && !(moved > options.largest_move_standard_errors)) break;
  }
  // The corrected parameters' errors from the coupled DEM's own
  // sensitivities: each searched parameter moved by its standard error,
  // the DEM run at the humidities it acts on. (`correction` has moved on
  // to the DEM's difference at the corrected parameters; the one the last
  // refit used is rebuilt from its predictions.)
  std::vector<double> fitted_with(dem_after.size());
  for (std::size_t i = 0; i < fitted_with.size(); ++i)
    fitted_with[i] = corrected.predicted_uC_per_kg[i] - (dem_after[i] - correction[i]);
  std::vector<DemSensitivity> sensitivities;
  for (std::size_t k = 0; k < corrected.parameters.size(); ++k) {
    const auto& p = corrected.parameters[k];
    if (p.at_bound || p.no_effect || p.from_profile || p.closed_form || !std::isfinite(p.standard_error)) continue;
    const double step = p.log_scale ? p.log10_standard_error : p.standard_error;
    const double moved = p.log_scale ? p.value * std::pow(10.0, step) : p.value + step;
    if (moved > p.upper) continue;  // no room above: the reduced model's error stands
    CandidateFit shifted = corrected;
    const auto m = static_cast<std::size_t>(
        std::find(corrected.mechanisms.begin(), corrected.mechanisms.end(), p.mechanism) - corrected.mechanisms.begin());
    const dem::MechanismSpec* spec = dem::FindMechanism(p.mechanism);
    std::size_t index = 0;
    while (index < spec->parameters.size() && spec->parameters[index].name != p.name) ++index;
    std::vector<std::size_t> at;
    for (std::size_t h = 0; h < corrected.rh_percent.size(); ++h)
      if (std::isnan(p.rh_percent) || corrected.rh_percent[h] == p.rh_percent) {
        shifted.values[h][m][index] = moved;
        at.push_back(h);
      }
    DemSensitivity d;
    d.parameter = k;
    d.step = step;
    d.at_fit_uC_per_kg = dem_after;
    d.shifted_uC_per_kg = dem_after;
    const std::vector<double> moved_dem = dem_runs.AtFit(shifted, at);
    for (std::size_t i = 0; i < moved_dem.size(); ++i)
      if (!std::isnan(moved_dem[i])) d.shifted_uC_per_kg[i] = moved_dem[i];
    sensitivities.push_back(std::move(d));
  }
  ErrorsFromDemSensitivities(in.table, model, fitted_with, sensitivities, corrected, weighed);
  out.corrected = std::move(corrected);

  const double threshold = options.fidelity.threshold_rms_sigma;
  const double after = RmsOrMinusOne(out.after);
  out.lines.push_back("");
  // The reduced model's error judged by what it does to the parameters: the
  // first correction's largest move, in the parameters' standard errors.
  const double first_move = out.rounds.empty() ? kNan : out.rounds.front().largest_move_standard_errors;
  out.lines.push_back("Fidelity check: the coupled DEM at " + out.candidate +
                      "'s fitted parameters differs from the reduced model by " + Rounded(RmsOrMinusOne(out.before)) +
                      " sigma RMS" +
                      (std::isfinite(first_move)
                           ? "; held as a correction it moves the fitted parameters by up to " + Rounded(first_move) +
                                 " standard errors (what the reduced model's error does to them)"
                           : std::string()) +
                      ".");
  out.lines.push_back("Corrected by the coupled DEM (its difference held as a correction and the parameters refitted, " +
                      std::to_string(out.rounds.size()) + (out.rounds.size() == 1 ? " round" : " rounds") +
                      "; standard errors from the coupled DEM's sensitivities): " +
                      DescribeParameters(out.corrected) + "; Delta phi " + DescribeDeltaPhi(out.corrected) +
                      "; chi^2/dof " + Rounded(out.corrected.reduced_chi2()) + ", held-out error " +
                      Rounded(out.corrected.held_out_rms_sigma) + " sigma RMS.");
  out.lines.push_back("At the corrected parameters the coupled DEM and the corrected reduced model differ by " +
                      Rounded(after) + " sigma RMS" +
                      (out.after.flagged ? " (above " + RoundTripText(threshold) +
                                               ": the reduced model is not to be trusted here)"
                                         : " (below " + RoundTripText(threshold) + ")") +
                      ".");
  if (out.after.flagged)
    out.flag = "Fidelity flag: at the chosen model's corrected parameters the coupled DEM still differs from the "
               "reduced model by " + Rounded(out.after.rms_sigma) + " sigma RMS (above " + RoundTripText(threshold) +
               "): this verdict rests on a reduced model not to be trusted here.";
  return out;
}

}  // namespace tribo::calibration
