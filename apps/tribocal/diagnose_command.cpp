// `tribocal diagnose`: the request made from the options, then the calibration
// library (the reduced forward model, calibration::Diagnose, and the coupled
// DEM's check and correction of the chosen model) and its result files,
// staged in the output folder with the plots.
#include "diagnose_command.hpp"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <map>
#include <memory>

#include "calibration_command.hpp"
#include "plots.hpp"
#include "progress.hpp"
#include "tribo/calibration/dem_correction.hpp"
#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/forward_runs.hpp"
#include "tribo/calibration/mechanics_candidates.hpp"
#include "tribo/calibration/response_cache.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"

namespace tribo::app {

namespace {

// The mechanics candidates asked for: every one for "all", none for "none".
std::vector<std::string> MechanicsKeywords(const std::vector<std::string>& asked) {
  std::vector<std::string> out;
  for (const std::string& k : asked) {
    if (k == "none") continue;
    if (k == "all") {
      for (const auto& spec : calibration::MechanicsRegistry()) out.push_back(spec.keyword);
      continue;
    }
    out.push_back(k);
  }
  calibration::CheckMechanicsKeywords(out, "--bed-mechanics");
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

// The mechanics candidates' grid runs: planned on every rank, spread over
// the ranks (RunGroup::Share), each from the cache when it holds the run
// long enough. Every rank ends with every run's response.
struct MechanicsRuns {
  std::vector<calibration::MechanicsGrid> grids;
  std::vector<calibration::MechanicsRun> runs;
  std::vector<calibration::ChargingResponse> responses;  // per run
  int simulated = 0, from_cache = 0;
};

MechanicsRuns RunMechanicsGrids(const calibration::PreparedCalibration& run, const std::vector<std::string>& keywords,
                                const calibration::RunGroup& group, bool progress) {
  MechanicsRuns out;
  if (keywords.empty()) return out;
  const auto& in = run.inputs;
  const calibration::ResponseCache cache(run.request.cache_directory);
  for (const std::string& k : keywords)
    out.grids.push_back(calibration::PlanMechanicsGrid(in.bed, *calibration::FindMechanics(k),
                                                       in.table.RelativeHumidities(), in.longest_time_s, out.runs));
  const int threads = in.bed.simulation.num_threads;
  ProgressBars bars(progress && group.is_root());
  // Each run as {simulated (1) or cached (0), sample count, times..., q/m...}.
  const auto shared = group.Share(out.runs.size(), [&](std::size_t k) {
    const calibration::MechanicsRun& r = out.runs[k];
    const std::string key = calibration::RunKey("tribocal mechanics response 1", run.request.build_id, threads,
                                                r.condition.Describe() + "\n" + r.details, in.config.source_text);
    std::optional<calibration::ChargingResponse> response = cache.Load(key);
    const bool simulate = !response || !response->Covers(r.experiment_time_s);
    if (simulate) {
      const std::string label = "diagnose: bed mechanics " + std::to_string(k + 1) + "/" +
                                std::to_string(out.runs.size()) + " (" +
                                r.details.substr(std::string("mechanics ").size()) + ", " + r.condition.Describe() + ")";
      response = calibration::WithProgress(
          bars, label, [&](const auto& on_steps) { return calibration::SimulateMechanicsRun(r, on_steps); });
      cache.Store(key, *response);
    }
    std::vector<double> packed = {simulate ? 1.0 : 0.0, static_cast<double>(response->time_s.size())};
    packed.insert(packed.end(), response->time_s.begin(), response->time_s.end());
    packed.insert(packed.end(), response->q_per_m_uC_per_kg_per_eV.begin(), response->q_per_m_uC_per_kg_per_eV.end());
    return packed;
  });
  for (const std::vector<double>& packed : shared) {
    const auto n = static_cast<std::ptrdiff_t>(packed.at(1));
    calibration::ChargingResponse r;
    r.time_s.assign(packed.begin() + 2, packed.begin() + 2 + n);
    r.q_per_m_uC_per_kg_per_eV.assign(packed.begin() + 2 + n, packed.begin() + 2 + 2 * n);
    out.responses.push_back(std::move(r));
    (packed[0] == 1.0 ? out.simulated : out.from_cache) += 1;
  }
  return out;
}

// The grids filled with the runs' responses, and the config's bed on the
// same packing: the forward model's own run of its first packing.
std::vector<calibration::MechanicsGrid> MechanicsGrids(const calibration::PreparedCalibration& run,
                                                       MechanicsRuns& shared, ProgressBars& bars) {
  if (shared.grids.empty()) return {};
  const auto& in = run.inputs;
  const calibration::ResponseCache cache(run.request.cache_directory);
  const int threads = in.bed.simulation.num_threads;
  std::map<calibration::BedCondition, calibration::ChargingResponse> config;
  for (const auto& [condition, until] : in.longest_time_s) {
    const std::string key = calibration::RunKey("tribocal charging response 1", run.request.build_id, threads,
                                                condition.Describe(), in.config.source_text);
    std::optional<calibration::ChargingResponse> cached = cache.Load(key);
    if (!cached || !cached->Covers(until)) {
      // No cache: simulate it (the same run).
      calibration::MechanicsRun plain;
      plain.condition = condition;
      plain.experiment_time_s = until;
      plain.bed = in.bed;
      cached = calibration::WithProgress(bars, "diagnose: bed mechanics reference (" + condition.Describe() + ")",
                                         [&](const auto& on_steps) { return calibration::SimulateMechanicsRun(plain, on_steps); });
    }
    config[condition] = *cached;
  }
  auto respond = [&](const calibration::MechanicsRun& r) {
    return shared.responses.at(static_cast<std::size_t>(&r - shared.runs.data()));
  };
  calibration::FillMechanicsGrids(shared.grids, shared.runs, respond, config);
  return std::move(shared.grids);
}

}  // namespace

DiagnoseReport RunDiagnose(const DiagnoseRequest& request) {
  calibration::CheckBaselineBed(dem::ReadBedConfig(request.calibration.config_path));
  calibration::CheckMechanismKeywords(request.mechanisms, "--mechanisms");  // before any run
  const std::vector<std::string> bed_mechanics = MechanicsKeywords(request.bed_mechanics);
  calibration::CalibrationRequest fit = request.calibration;
  fit.forward_model = "reduced";
  fit.realizations = request.realizations;
  fit = CalibrationRequestOf(std::move(fit), request.cache_directory, request.output_directory);
  MechanicsRuns mechanics;
  std::optional<CalibrationCommand> command = PrepareCommand(
      fit, request.output_directory, calibration::DiagnoseOutputNames(), request.progress, {},
      [&](const calibration::PreparedCalibration& run, const calibration::RunGroup& group) {
        mechanics = RunMechanicsGrids(run, bed_mechanics, group, request.progress);
      });
  DiagnoseReport report;
  if (!command) {
    report.wrote_results = false;
    return report;
  }
  const calibration::PreparedCalibration& run = command->run;
  OutputFolder& folder = *command->folder;
  const auto& model = dynamic_cast<const calibration::ReducedChargingModel&>(*run.forward.model);
  report.output_directory = request.output_directory;
  report.ranks = run.mpi_ranks;
  report.simulated = run.forward.simulated;
  report.from_cache = run.forward.from_cache;

  calibration::DiagnosisOptions options;
  options.pairs = request.pairs;
  options.mechanisms = request.mechanisms;
  options.threads = run.inputs.bed.simulation.num_threads;
  options.sigma_trusted = request.sigma_trusted;
  options.keep_all = request.keep_all;
  ProgressBars bars(request.progress);
  report.mechanics_simulated = mechanics.simulated;
  report.mechanics_from_cache = mechanics.from_cache;
  options.mechanics = MechanicsGrids(run, mechanics, bars);
  bool fitting = false;
  options.progress = [&](int done, int total, const std::string&) {
    if (!fitting) bars.Begin("diagnose: candidate fits", static_cast<double>(total));
    fitting = true;
    bars.Update(static_cast<double>(done));
  };
  const calibration::DiagnosisReport r = calibration::Diagnose(run.inputs.table, model, options);
  if (fitting) bars.End();
  if (!r.packing_warning.empty()) std::cerr << "tribocal: warning: " << r.packing_warning << "\n";
  report.verdict = calibration::VerdictName(r.verdict);
  report.headline = r.headline;
  report.candidates = static_cast<int>(r.candidates.size());
  if (r.chosen >= 0) report.chosen = r.candidates[static_cast<std::size_t>(r.chosen)].name;

  std::optional<calibration::DemCorrection> correction;
  if (request.fidelity && r.chosen >= 0) {
    calibration::DemCorrectionOptions dem;
    dem.cache_directory = run.request.cache_directory;
    dem.build_id = run.request.build_id;
    correction = calibration::CorrectByDem(run.inputs, model, r, options, bars, dem);
    report.fidelity_rms_sigma = correction->after.readings.empty() ? -1.0 : correction->after.rms_sigma;
    report.fidelity_flagged = correction->after.flagged;
    if (std::isfinite(correction->expected_rms_sigma)) report.fidelity_expected_rms_sigma = correction->expected_rms_sigma;
    if (report.fidelity_flagged) std::cerr << "tribocal: warning: " << correction->flag << " (diagnosis.h5)\n";
  }

  WriteResultFiles(folder, calibration::DiagnosisResultFiles(run, r, correction));
  if (request.plot) {
    const auto dir = folder.File("residual_map.png").parent_path();
    PlotResidualMap(dir, r, run.inputs.table, folder.File("residual_map.png"));
    PlotReadings(dir, r, run.inputs.table, folder.File("q_per_m.png"));
    PlotRanking(dir, r, folder.File("ranking.png"));
    PlotParameters(dir, r, folder.File("parameters.png"));
  }
  folder.Commit();
  return report;
}

}  // namespace tribo::app
