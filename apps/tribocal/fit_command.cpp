#include "fit_command.hpp"

#include "fit_runs.hpp"

#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "progress.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/calibration/forward_model.hpp"
#include "tribo/calibration/humidity_curve_fit.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"
#include "tribo/calibration/response_cache.hpp"
#include "tribo/calibration/result_tables.hpp"
#include "tribo/calibration/run_group.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/calibration/work_function_fit.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::app {
namespace fs = std::filesystem;
using calibration::BedCondition;
using calibration::ChargingResponse;
using calibration::CurveFit;
using calibration::CurveChoice;
using calibration::ExperimentTable;
using calibration::Measurement;
using calibration::WorkFunctionFit;

namespace {

std::string Text(double value) { return calibration::RoundTripText(value); }

double Nan() { return std::numeric_limits<double>::quiet_NaN(); }



FitInputs ReadInputs(const FitRequest& request) {
  FitInputs in;
  in.table = calibration::ReadExperimentTable(request.table_path, request.sigma);
  in.config = dem::ReadBedConfig(request.config_path);
  in.config_text = in.config.source_text;
  const dem::BedConfig& c = in.config;
  if (c.insertion_method != "random")
    throw ConfigError(c.Where("insertion.method") + ": insertion.method must be \"random\" for a fit (the bed is "
                      "built anew for each mass loading of the table); got \"" + c.insertion_method + "\"");
  if (!c.simulation.charging.enabled)
    throw ConfigError(c.Where("charging.enabled") + ": charging.enabled must be true for a fit; got false");
  if (c.simulation.charging.electrostatic_forces)
    throw ConfigError(c.Where("charging.electrostatic_forces") +
                      ": charging.electrostatic_forces must be false for a fit (with forces, q/m is not "
                      "proportional to Delta phi, which the fit's forward model uses); got true");
  if (request.forward_model != "coupled" && request.forward_model != "reduced")
    throw ConfigError("--forward-model must be \"coupled\" or \"reduced\"; got \"" + request.forward_model + "\"");
  if (request.realizations < 1 || request.realizations > 100)
    throw ConfigError("--realizations must be in [1, 100]; got " + std::to_string(request.realizations));
  in.bed = calibration::BedFromConfig(c, request.threads);
  // A humidity whose readings are all at time 0 says nothing of Delta phi
  // (no charge has moved yet).
  for (const double rh : in.table.RelativeHumidities()) {
    const auto rows = in.table.AtHumidity(rh);
    if (std::none_of(rows.begin(), rows.end(), [](const Measurement& m) { return m.time_s > 0.0; }))
      throw InputError(request.table_path + ":" + std::to_string(rows.front().line) + ": every reading at rh_percent " +
                       Text(rh) + " is at time_s 0, before any charge moves: Delta phi cannot be fitted there");
  }
  std::map<BedCondition, int> first_line;
  for (const Measurement& m : in.table.rows) {
    double& t = in.longest_time_s[BedCondition::Of(m)];
    t = std::max(t, m.time_s);
    first_line.emplace(BedCondition::Of(m), m.line);
  }
  // Every bed is checked (and its spheres inserted once) before any runs.
  for (const auto& [condition, time] : in.longest_time_s) {
    try {
      calibration::CheckResponseRun(in.bed, condition, time);
    } catch (const ConfigError& e) {
      throw ConfigError(request.table_path + ":" + std::to_string(first_line.at(condition)) + " with " +
                        request.config_path + ": " + e.what());
    }
  }
  return in;
}


const std::vector<std::string> kFitOutputs = {
    "work_function_fit.csv", "residuals.csv", "predicted_curves.csv", "humidity_curves.csv", "delta_phi_curve.csv",
    "humidity_curve.toml",   "fit.json",      "fit.h5",               "fit.png",             "q_per_m.png",
    "fidelity.csv"};
const std::vector<std::string> kValidateOutputs = {"validation.csv", "validation_summary.csv", "validation.json",
                                                   "validation.h5", "validation.png"};

}  // namespace

void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  out.flush();
  if (!out) throw InputError("cannot write " + path.string());
}

namespace {

std::string CacheDirectory(const FitRequest& request, const fs::path& out_dir) {
  const std::string dir = request.cache_directory.value_or((out_dir / "responses").string());
  return dir == "none" ? "" : dir;
}

// What the forward model is built from: per bed condition and realization
// (packing), the response at 1 eV and, for the reduced model, the run's record
// and the record of an initial charge's relaxation on the same packing.
struct ForwardRuns {
  std::map<BedCondition, std::vector<ChargingResponse>> responses;
  calibration::ReducedChargingModel::Records records, relaxation;
};

// Every bed condition and realization: from the cache when it has the run
// long enough, else simulated (and stored); the runs are shared out over
// the MPI ranks, and every rank gets every response (and record).
ForwardRuns Responses(const FitInputs& in, const FitRequest& request, const fs::path& out_dir,
                      const calibration::RunGroup& group, FitReport& report, nlohmann::json& record) {
  const calibration::ResponseCache cache(CacheDirectory(request, out_dir));
  const calibration::RecordCache records(CacheDirectory(request, out_dir));
  const bool reduced = request.forward_model == "reduced";
  const std::vector<std::pair<BedCondition, double>> conditions(in.longest_time_s.begin(), in.longest_time_s.end());
  const auto k_runs = static_cast<std::size_t>(request.realizations);
  // Realization r packs the bed with insertion seed (the config's) + r.
  auto bed_of = [&](std::size_t r) {
    calibration::DemBed bed = in.bed;
    bed.insertion.seed += r;
    return bed;
  };
  // The key: what makes the run (the config as written, the condition, the
  // seed and the threads, which fix the order of the force sums), not how
  // long it ran.
  auto key_of = [&](const BedCondition& condition, std::size_t r) {
    return "tribocal charging response 1\nbuild " TRIBOCAL_BUILD_ID "\nthreads " +
           std::to_string(in.bed.simulation.num_threads) + "\n" + condition.Describe() +
           (r > 0 ? "\ninsertion.seed " + std::to_string(bed_of(r).insertion.seed) : std::string()) + "\nconfig:\n" +
           in.config_text;
  };
  auto record_key = [&](const BedCondition& condition, std::size_t r) {
    return "tribocal charge record 6\n" + key_of(condition, r);
  };
  auto relaxation_key = [&](const BedCondition& condition, std::size_t r) {
    return "tribocal initial-charge relaxation record 4\n" + key_of(condition, r);
  };
  // Does a record reach the response's last time?
  auto covers = [](const std::optional<dem::ChargeRecord>& record, const ChargingResponse& response) {
    return record && !record->sample_vibration_time_s.empty() &&
           record->acceleration * record->sample_vibration_time_s.back() >= response.time_s.back();
  };
  // Each result travels as [from_cache, packed response, and for the reduced
  // model: size, packed record, size, packed relaxation record].
  const auto shared = group.Share(conditions.size() * k_runs, [&](std::size_t k) {
    const auto& [condition, time] = conditions[k / k_runs];
    const std::size_t r = k % k_runs;
    const std::string key = key_of(condition, r);
    std::optional<ChargingResponse> response = cache.Load(key);
    std::optional<dem::ChargeRecord> charge_record, relaxation_record;
    bool cached = response && response->Covers(time);
    if (cached && reduced) {
      charge_record = records.Load(record_key(condition, r));
      relaxation_record = records.Load(relaxation_key(condition, r));
      cached = covers(charge_record, *response) && covers(relaxation_record, *response);
    }
    if (!cached) {
      std::string label = "fit: bed " + std::to_string(k / k_runs + 1) + "/" + std::to_string(conditions.size()) + " (" +
                          condition.Describe() + (k_runs > 1 ? ", packing " + std::to_string(r + 1) : "") + ")";
      if (group.size() > 1) label += " on rank " + std::to_string(group.rank());
      ProgressBar bar(label, 1.0, request.progress);
      const calibration::DemBed bed = bed_of(r);
      dem::ChargeRecord fresh;
      const calibration::ChargeSeries series = calibration::SimulateChargeSeries(
          bed, condition, 1.0, time, std::nullopt,
          [&](std::int64_t done, std::int64_t total) { bar.Update(static_cast<double>(done) / static_cast<double>(total)); },
          reduced ? &fresh : nullptr);
      bar.Finish();
      response = ChargingResponse{series.time_s, series.q_per_m_uC_per_kg};
      cache.Store(key, *response);
      if (reduced) {
        ProgressBar relaxing(label + ", initial-charge relaxation", 1.0, request.progress);
        dem::ChargeRecord relaxed;
        calibration::SimulateRelaxationRecord(
            bed, condition, time,
            [&](std::int64_t done, std::int64_t total) {
              relaxing.Update(static_cast<double>(done) / static_cast<double>(total));
            },
            &relaxed);
        relaxing.Finish();
        records.Store(record_key(condition, r), fresh);
        records.Store(relaxation_key(condition, r), relaxed);
        charge_record = std::move(fresh);
        relaxation_record = std::move(relaxed);
      }
    }
    std::vector<double> packed{cached ? 1.0 : 0.0};
    const std::vector<double> p = response->Packed();
    packed.insert(packed.end(), p.begin(), p.end());
    if (reduced) {
      for (const dem::ChargeRecord* one : {&*charge_record, &*relaxation_record}) {
        const std::vector<double> q = calibration::PackRecord(*one);
        packed.push_back(static_cast<double>(q.size()));
        packed.insert(packed.end(), q.begin(), q.end());
      }
    }
    return packed;
  });
  ForwardRuns runs;
  for (std::size_t k = 0; k < shared.size(); ++k) {
    const auto& condition = conditions[k / k_runs].first;
    const std::size_t r = k % k_runs;
    const std::vector<double>& p = shared[k];
    const bool cached = p[0] != 0.0;
    ChargingResponse response = ChargingResponse::Unpacked(p.data() + 1);
    const std::size_t response_size = 1 + 2 * response.time_s.size();
    if (reduced) {
      std::size_t at = 1 + response_size;
      for (auto* into : {&runs.records, &runs.relaxation}) {
        const auto size = at < p.size() ? static_cast<std::size_t>(p[at]) : 0;
        if (at >= p.size() || size > p.size() - at - 1) throw InputError("a charge record arrived damaged from its rank");
        (*into)[condition].push_back(std::make_shared<const dem::ChargeRecord>(calibration::UnpackRecord(p.data() + at + 1, size)));
        at += 1 + size;
      }
    }
    ++(cached ? report.from_cache : report.simulated);
    record.push_back({{"mass_loading_g", condition.mass_loading_g},
                      {"frequency_hz", condition.frequency_hz > 0 ? nlohmann::json(condition.frequency_hz) : nlohmann::json()},
                      {"amplitude_mm", condition.amplitude_mm > 0 ? nlohmann::json(condition.amplitude_mm) : nlohmann::json()},
                      {"spheres", calibration::SpheresForMass(in.bed, condition.mass_loading_g)},
                      {"insertion_seed", bed_of(r).insertion.seed},
                      {"simulated_to_experiment_time_s", response.time_s.back()},
                      {"from_cache", cached},
                      {"rank", static_cast<int>(k % static_cast<std::size_t>(group.size()))},
                      {"cache_file", cache.enabled() ? nlohmann::json(cache.PathFor(key_of(condition, r))) : nlohmann::json()},
                      {"record_file", reduced && records.enabled() ? nlohmann::json(records.PathFor(record_key(condition, r)))
                                                                 : nlohmann::json()},
                      {"relaxation_record_file", reduced && records.enabled()
                                                     ? nlohmann::json(records.PathFor(relaxation_key(condition, r)))
                                                     : nlohmann::json()}});
    runs.responses[condition].push_back(std::move(response));
  }
  return runs;
}

nlohmann::json InputsRecord(const FitInputs& in, const FitRequest& request, const char* command) {
  return {{"command", std::string("tribocal ") + command},
          {"table", request.table_path},
          {"table_comments", in.table.comments},
          {"sigma_source", in.table.sigma_source},
          {"table_dialect", in.table.dialect.empty() ? std::string("comma-separated") : in.table.dialect},
          {"unused_columns", in.table.unused_columns.empty()
                                 ? std::string("none")
                                 : [&] {
                                     std::string u;
                                     for (const auto& c : in.table.unused_columns) u += (u.empty() ? "" : ", ") + c;
                                     return u + ": read and checked, not used by the models";
                                   }()},
          {"table_text", FileText(request.table_path)},
          {"config", request.config_path},
          {"config_text", in.config_text},
          {"threads", in.bed.simulation.num_threads},
          {"acceleration", in.bed.simulation.charging.acceleration},
          {"forward_model", request.forward_model == "reduced"
                                ? "reduced: the charge model replayed on the record of the coupled DEM run at 1 eV per "
                                  "bed condition (reduced_kinetics.hpp; for the baseline the DEM to rounding)"
                                : "coupled DEM at 1 eV per bed condition, q/m scaled by Delta phi (exact: charging "
                                  "without electrostatic forces is linear in Delta phi)"},
          {"realizations", request.realizations},
          {"model_variance", request.realizations > 1
                                 ? "the variance of q/m over the realizations (packings), at the fitted Delta phi, is "
                                   "added to each reading's sigma^2 and Delta phi fitted again"
                                 : "none (one packing)"}};
}

calibration::ResultTable FitsTable(const std::vector<WorkFunctionFit>& fits) {
  std::vector<double> rh, phi, se, chi2, n, reduced, converged, at_bound;
  for (const auto& f : fits) {
    rh.push_back(f.rh_percent);
    phi.push_back(f.work_function_difference_eV);
    se.push_back(f.standard_error_eV);
    chi2.push_back(f.chi2);
    n.push_back(f.num_points);
    reduced.push_back(f.reduced_chi2());
    converged.push_back(f.converged ? 1.0 : 0.0);
    at_bound.push_back(f.at_bound ? 1.0 : 0.0);
  }
  calibration::ResultTable t{"work_function_fit", {}};
  t.Number("rh_percent", "%", rh)
      .Number("work_function_difference_eV", "eV", phi)
      .Number("standard_error_eV", "eV", se)
      .Number("chi2", "1", chi2)
      .Number("num_points", "1", n)
      .Number("reduced_chi2", "1", reduced)
      .Number("converged", "1", converged)
      .Number("at_bound", "1", at_bound);
  return t;
}

// A result table as JSON records, one object per row (NaN as null).
nlohmann::json TableRecords(const calibration::ResultTable& t) {
  nlohmann::json rows = nlohmann::json::array();
  for (std::size_t r = 0; r < t.rows(); ++r) {
    nlohmann::json row = nlohmann::json::object();
    for (const auto& c : t.columns) {
      if (!c.texts.empty()) row[c.name] = c.texts[r];
      else row[c.name] = std::isnan(c.numbers[r]) ? nlohmann::json() : nlohmann::json(c.numbers[r]);
    }
    rows.push_back(row);
  }
  return rows;
}

calibration::ResultTable ResidualsTable(const std::vector<WorkFunctionFit>& fits) {
  std::vector<double> line, rh, mass, time, measured, predicted, sigma, normalized;
  for (const auto& f : fits)
    for (const auto& r : f.residuals) {
      line.push_back(r.line);
      rh.push_back(f.rh_percent);
      mass.push_back(r.mass_loading_g);
      time.push_back(r.time_s);
      measured.push_back(r.measured_uC_per_kg);
      predicted.push_back(r.predicted_uC_per_kg);
      sigma.push_back(r.sigma_uC_per_kg);
      normalized.push_back(r.normalized());
    }
  calibration::ResultTable t{"residuals", {}};
  t.Number("line", "1", line)
      .Number("rh_percent", "%", rh)
      .Number("mass_loading_g", "g", mass)
      .Number("time_s", "s", time)
      .Number("measured_uC_per_kg", "uC/kg", measured)
      .Number("predicted_uC_per_kg", "uC/kg", predicted)
      .Number("sigma_uC_per_kg", "uC/kg", sigma)
      .Number("normalized_residual", "1", normalized);
  return t;
}

nlohmann::json NumberOrNullJson(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

nlohmann::json CurveJson(const CurveFit& c, int rank) {
  nlohmann::json parameters = nlohmann::json::object(), errors = nlohmann::json::object();
  const auto names = calibration::CurveParameterNames(c.form, c.parameters.size() / 2);
  for (std::size_t k = 0; k < names.size(); ++k) {
    parameters[names[k]] = c.parameters[k];
    errors[names[k]] = NumberOrNullJson(c.standard_errors[k]);
  }
  nlohmann::json cov = nlohmann::json::array();
  const std::size_t n = c.parameters.size();
  for (std::size_t i = 0; i < n && c.covariance.size() == n * n; ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (std::size_t j = 0; j < n; ++j) row.push_back(NumberOrNullJson(c.covariance[i * n + j]));
    cov.push_back(row);
  }
  return {{"rank", rank},
          {"form", calibration::CurveFormName(c.form)},
          {"parameters", parameters},
          {"standard_errors", errors},
          {"covariance", cov},
          {"reduced_chi2", NumberOrNullJson(c.reduced_chi2())},
          {"p_value", NumberOrNullJson(c.p_value)},
          {"chi2", c.chi2},
          {"aicc", c.aicc_defined ? nlohmann::json(c.aicc) : nlohmann::json()},
          {"leave_one_out_rms_eV", c.leave_one_out_defined ? nlohmann::json(c.leave_one_out_rms_eV) : nlohmann::json()},
          {"converged", c.converged},
          {"at_bound", c.at_bound}};
}

calibration::ResultTable CurvesTable(const std::vector<CurveFit>& curves) {
  std::vector<double> rank, k, chi2, red, pval, aicc, loo, converged;
  std::vector<std::string> form, parameters;
  for (const auto& c : curves) {
    const auto names = calibration::CurveParameterNames(c.form, c.parameters.size() / 2);
    std::string params;
    for (std::size_t j = 0; j < names.size(); ++j)
      params += (j ? "; " : "") + names[j] + "=" + Text(c.parameters[j]) + " +- " + Text(c.standard_errors[j]);
    rank.push_back(static_cast<double>(rank.size() + 1));
    form.push_back(calibration::CurveFormName(c.form));
    k.push_back(static_cast<double>(c.num_parameters));
    chi2.push_back(c.chi2);
    red.push_back(c.reduced_chi2());
    pval.push_back(c.p_value);
    aicc.push_back(c.aicc_defined ? c.aicc : Nan());
    loo.push_back(c.leave_one_out_defined ? c.leave_one_out_rms_eV : Nan());
    converged.push_back(c.converged ? 1.0 : 0.0);
    parameters.push_back(params);
  }
  calibration::ResultTable t{"humidity_curves", {}};
  t.Number("rank", "1", rank)
      .Text("form", form)
      .Number("num_parameters", "1", k)
      .Number("chi2", "1", chi2)
      .Number("reduced_chi2", "1", red)
      .Number("p_value", "1", pval)
      .Number("aicc", "1", aicc)
      .Number("leave_one_out_rms_eV", "eV", loo)
      .Number("converged", "1", converged)
      .Text("parameters", parameters);
  return t;
}

// Every curve's parameters and their covariance, one row per pair (what
// `tribocal export` reads back to draw a curve's band).
calibration::ResultTable CurveParametersTable(const std::vector<CurveFit>& curves) {
  std::vector<std::string> form, name;
  std::vector<double> value, se;
  for (const auto& c : curves) {
    const auto names = calibration::CurveParameterNames(c.form, c.parameters.size() / 2);
    for (std::size_t j = 0; j < names.size(); ++j) {
      form.push_back(calibration::CurveFormName(c.form));
      name.push_back(names[j]);
      value.push_back(c.parameters[j]);
      se.push_back(c.standard_errors[j]);
    }
  }
  calibration::ResultTable t{"curve_parameters", {}};
  t.Text("form", form).Text("parameter", name).Number("value", "the unit in the parameter's name", value)
      .Number("standard_error", "the unit in the parameter's name", se);
  return t;
}

calibration::ResultTable CurveCovarianceTable(const std::vector<CurveFit>& curves) {
  std::vector<std::string> form, row, column;
  std::vector<double> cov;
  for (const auto& c : curves) {
    const auto names = calibration::CurveParameterNames(c.form, c.parameters.size() / 2);
    const std::size_t n = names.size();
    if (c.covariance.size() != n * n) continue;
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = 0; j < n; ++j) {
        form.push_back(calibration::CurveFormName(c.form));
        row.push_back(names[i]);
        column.push_back(names[j]);
        cov.push_back(c.covariance[i * n + j]);
      }
  }
  calibration::ResultTable t{"curve_covariance", {}};
  t.Text("form", form).Text("row_parameter", row).Text("column_parameter", column)
      .Number("covariance", "the product of the two parameters' units", cov);
  return t;
}

// Delta phi of every fitted form on a 1 % grid over 0-100 % RH.
calibration::ResultTable CurveGridTable(const std::vector<CurveFit>& curves) {
  calibration::ResultTable t{"delta_phi_curve", {}};
  std::vector<double> rh;
  for (int x = 0; x <= 100; ++x) rh.push_back(x);
  t.Number("rh_percent", "%", rh);
  for (const auto& c : curves) {
    std::vector<double> phi;
    for (double x : rh) phi.push_back(c.Evaluate(x));
    t.Number("delta_phi_" + calibration::CurveFormName(c.form) + "_eV", "eV", phi);
  }
  return t;
}

// The simulated responses (HDF5 only; the cache holds them as CSV).
calibration::ResultTable ResponsesTable(const std::map<BedCondition, ChargingResponse>& responses) {
  std::vector<double> bed, mass, frequency, amplitude, time, q;
  int k = 0;
  for (const auto& [condition, r] : responses) {
    for (std::size_t j = 0; j < r.time_s.size(); ++j) {
      bed.push_back(k);
      mass.push_back(condition.mass_loading_g);
      frequency.push_back(condition.frequency_hz > 0 ? condition.frequency_hz : Nan());
      amplitude.push_back(condition.amplitude_mm > 0 ? condition.amplitude_mm : Nan());
      time.push_back(r.time_s[j]);
      q.push_back(r.q_per_m_uC_per_kg_per_eV[j]);
    }
    ++k;
  }
  calibration::ResultTable t{"responses", {}};
  t.Number("bed", "1", bed)
      .Number("mass_loading_g", "g", mass)
      .Number("frequency_hz", "Hz (NaN: the config's)", frequency)
      .Number("amplitude_mm", "mm (NaN: the config's)", amplitude)
      .Number("experiment_time_s", "s", time)
      .Number("q_per_m_uC_per_kg_per_eV", "uC/kg/eV", q);
  return t;
}

}  // namespace

calibration::ResultAttributes InputAttributes(const nlohmann::json& record) {
  calibration::ResultAttributes a;
  for (const auto& [key, value] : record.items()) {
    if (key == "responses" || key == "work_function_fits" || key == "humidity_curves" || key == "conditions")
      continue;  // those are the tables
    a.emplace_back("tribocal." + key, value.is_string() ? value.get<std::string>() : value.dump());
  }
  return a;
}

namespace {

// The selected curve tabulated for `tribocal simulate` ([charging.humidity_curve],
// piecewise linear), over the humidities the table covers.
std::string HumidityCurveToml(const CurveFit& c, double rh_lo, double rh_hi, const std::string& source,
                              const std::string& why) {
  std::ostringstream rh, phi;
  const int points = 21;
  for (int k = 0; k < points; ++k) {
    const double x = rh_lo + (rh_hi - rh_lo) * k / (points - 1);
    rh << (k ? ", " : "") << Text(x);
    phi << (k ? ", " : "") << Text(c.Evaluate(x));
  }
  return "# Delta phi(RH) fitted by tribocal fit to " + source + ": the " + calibration::CurveFormName(c.form) +
         " curve (" + why + "), tabulated over the table's humidities.\n# Paste into a `tribocal simulate` config.\n"
         "[charging.humidity_curve]\nrh_percent = [" + rh.str() + "]\nwork_function_difference_eV = [" + phi.str() +
         "]\n";
}

}  // namespace

void RunGnuplot(const fs::path& script, const fs::path& png, const char* what) {
  const std::string command = "gnuplot '" + script.string() + "' > /dev/null 2>&1";
  const int status = std::system(command.c_str());
  std::error_code ec;
  fs::remove(script, ec);
  if (status != 0) {
    fs::remove(png, ec);
    std::cerr << "tribocal: warning: gnuplot failed or is missing; " << what << " not written\n";
  }
}

namespace {

void PlotFit(const fs::path& dir, const std::vector<CurveFit>& curves, const std::optional<CurveChoice>& choice,
             double rh_lo, double rh_hi, const fs::path& png) {
  const fs::path script = dir / "fit.gnuplot";
  {
    std::ofstream g(script);
    // The chosen curve's 1- and 2-sigma bands (the delta method), over the fitted range.
    const bool band = choice && std::isfinite(calibration::CurveSigma(choice->curve.form, choice->curve.parameters,
                                                                      choice->curve.covariance, 0.5 * (rh_lo + rh_hi)));
    if (band) {
      g << "$band << EOD\n";
      for (int k = 0; k <= 200; ++k) {
        const double x = rh_lo + (rh_hi - rh_lo) * k / 200.0;
        const double v = choice->curve.Evaluate(x);
        const double s = calibration::CurveSigma(choice->curve.form, choice->curve.parameters, choice->curve.covariance, x);
        g << Text(x) << " " << Text(v - 2 * s) << " " << Text(v + 2 * s) << " " << Text(v - s) << " " << Text(v + s)
          << "\n";
      }
      g << "EOD\n";
    }
    const double pad = std::max(2.0, 0.05 * (rh_hi - rh_lo));
    g << "set terminal pngcairo size 1000,900 noenhanced\nset output '" << png.string() << "'\n"
      << "set datafile separator ','\nset datafile columnheaders\nset grid\n"
      << "set multiplot layout 2,1 title 'tribocal fit'\n"
      << "set xlabel 'relative humidity [%]'\nset ylabel 'work-function difference [eV]'\nset key outside right top\n"
      << "set xrange [" << Text(std::max(0.0, rh_lo - pad)) << ":" << Text(std::min(100.0, rh_hi + pad)) << "]\n"
      << "set offsets 0, 0, graph 0.05, graph 0.05\n"
      << "plot ";
    if (band)
      g << "$band using 1:2:3 with filledcurves fc rgb '#d8e4f0' fs solid title '2 sigma band', "
        << "$band using 1:4:5 with filledcurves fc rgb '#a9c4e0' fs solid title '1 sigma band', ";
    g << "'" << (dir / "work_function_fit.csv").string()
      << "' using 'rh_percent':'work_function_difference_eV':'standard_error_eV' with yerrorbars pt 7 title 'fitted per humidity'";
    for (std::size_t k = 0; k < curves.size(); ++k) {
      const bool chosen = choice && curves[k].form == choice->curve.form;
      const bool best = k == 0 && curves[k].selectable();  // FitHumidityCurves ranks by AICc
      g << ", '" << (dir / "delta_phi_curve.csv").string() << "' using 1:" << k + 2 << " with lines lw "
        << (chosen ? 2.5 : 1.0) << " title '" << calibration::CurveFormName(curves[k].form)
        << (best ? (choice && choice->best_form_fails ? " (best AICc, fails its fit test)" : " (best AICc)") : "")
        << (chosen && !best ? " (used: no form fits)" : "") << "'";
    }
    g << "\nunset xrange\nset autoscale\nset offsets 0, 0, 0, 0\n"
      << "set xlabel 'measured q/m [uC/kg]'\nset ylabel 'predicted q/m [uC/kg]'\nset key outside right top\n"
      << "plot '" << (dir / "residuals.csv").string()
      << "' using 'measured_uC_per_kg':'predicted_uC_per_kg' with points pt 7 title 'readings', x with lines dt 2 title 'predicted = measured'\n"
      << "unset multiplot\n";
  }
  RunGnuplot(script, png, "fit.png");
}

// q/m(t) the fit predicts for every (humidity, bed condition) of the table,
// at the simulated samples up to the condition's longest reading there.
calibration::ResultTable PredictedCurvesTable(const ExperimentTable& table, const std::vector<WorkFunctionFit>& fits,
                                              const std::map<BedCondition, ChargingResponse>& responses) {
  std::vector<double> rh, mass, time, q;
  for (const auto& f : fits) {
    std::map<BedCondition, double> longest;
    for (const auto& m : table.AtHumidity(f.rh_percent)) {
      double& t = longest[BedCondition::Of(m)];
      t = std::max(t, m.time_s);
    }
    for (const auto& [condition, until] : longest) {
      const ChargingResponse& r = responses.at(condition);
      for (std::size_t k = 0; k < r.time_s.size() && r.time_s[k] <= until; ++k) {
        rh.push_back(f.rh_percent);
        mass.push_back(condition.mass_loading_g);
        time.push_back(r.time_s[k]);
        q.push_back(f.work_function_difference_eV * r.q_per_m_uC_per_kg_per_eV[k]);
      }
    }
  }
  calibration::ResultTable t{"predicted_curves", {}};
  t.Number("rh_percent", "%", rh)
      .Number("mass_loading_g", "g", mass)
      .Number("time_s", "s", time)
      .Number("predicted_uC_per_kg", "uC/kg", q);
  return t;
}

// q/m against time, a panel per mass loading: the readings with their sigma
// and the fitted model's curve at each humidity, so that a mismatch shows
// where in the charging curve it lies.
void PlotCurves(const fs::path& dir, const ExperimentTable& table, const fs::path& png) {
  const auto masses = table.MassLoadings();
  const auto humidities = table.RelativeHumidities();
  const fs::path script = dir / "q_per_m.gnuplot";
  {
    std::ofstream g(script);
    g << "set terminal pngcairo size 900," << 300 * masses.size() + 60 << " noenhanced\nset output '" << png.string()
      << "'\nset datafile separator ','\nset datafile columnheaders\nset grid\nset key outside right\n"
      << "set autoscale xfix\nset offsets graph 0.02, graph 0.02, graph 0.05, graph 0.05\n"
      << "set multiplot layout " << masses.size() << ",1 title 'tribocal fit: q/m readings (points) and the fit (lines)'\n"
      << "set xlabel 'experiment time [s]'\nset ylabel 'q/m [uC/kg]'\n";
    for (const double m : masses) {
      g << "set title 'mass loading " << Text(m) << " g'\nplot ";
      for (std::size_t k = 0; k < humidities.size(); ++k) {
        const std::string rh = Text(humidities[k]), mass = Text(m);
        const std::string pick = "(column('rh_percent') == " + rh + " && column('mass_loading_g') == " + mass;
        g << (k ? ", " : "") << "'" << (dir / "residuals.csv").string() << "' using 'time_s':" << pick
          << " ? column('measured_uC_per_kg') : 1/0):'sigma_uC_per_kg' with yerrorbars pt 7 ps 0.6 lc " << k + 1
          << " title 'RH " << rh << " %', '" << (dir / "predicted_curves.csv").string() << "' using 'time_s':" << pick
          << " ? column('predicted_uC_per_kg') : 1/0) with lines lw 1.5 lc " << k + 1 << " notitle";
      }
      g << "\n";
    }
    g << "unset multiplot\n";
  }
  RunGnuplot(script, png, "q_per_m.png");
}

}  // namespace

// nlohmann::json refuses invalid UTF-8 (a table's comment in Latin-1, say):
// such bytes are replaced in the records, not fatal.
std::string JsonText(const nlohmann::json& j) {
  return j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

namespace {

void CheckHoldout(const FitInputs& in, const FitRequest& request);


// The mean and the variance (n - 1) over the realizations, on the first's samples.
void MeanAndVariance(const std::map<BedCondition, std::vector<ChargingResponse>>& runs,
                     std::map<BedCondition, ChargingResponse>& mean, std::map<BedCondition, ChargingResponse>& variance) {
  for (const auto& [condition, list] : runs) {
    ChargingResponse m = list.front(), v = list.front();
    const std::size_t n = m.time_s.size(), k = list.size();
    for (std::size_t j = 0; j < n; ++j) {
      double sum = 0.0, sum2 = 0.0;
      for (const auto& r : list) {
        const double x = r.At(m.time_s[j]);
        sum += x;
        sum2 += x * x;
      }
      m.q_per_m_uC_per_kg_per_eV[j] = sum / static_cast<double>(k);
      v.q_per_m_uC_per_kg_per_eV[j] =
          k > 1 ? std::max(0.0, (sum2 - sum * sum / static_cast<double>(k)) / static_cast<double>(k - 1)) : 0.0;
    }
    mean.emplace(condition, std::move(m));
    if (k > 1) variance.emplace(condition, std::move(v));
  }
}

// The readings with the packings' scatter added to their variance:
// sigma^2 + (Delta phi(RH) Var(q/m per eV)(t)), Delta phi from the first fit.
std::vector<Measurement> WithModelVariance(std::span<const Measurement> rows, double work_function_difference_eV,
                                           const std::map<BedCondition, ChargingResponse>& variance) {
  std::vector<Measurement> out(rows.begin(), rows.end());
  if (variance.empty()) return out;
  for (Measurement& m : out) {
    const double var = variance.at(BedCondition::Of(m)).At(m.time_s);
    m.sigma_uC_per_kg = std::sqrt(m.sigma_uC_per_kg * m.sigma_uC_per_kg +
                                  work_function_difference_eV * work_function_difference_eV * var);
  }
  return out;
}

// Delta phi at one humidity; with realizations, fitted again with the model
// variance at the first estimate.
WorkFunctionFit FitOneHumidity(std::span<const Measurement> rows, const calibration::ForwardModel& model,
                               const std::map<BedCondition, ChargingResponse>& variance) {
  WorkFunctionFit fit = calibration::FitWorkFunction(rows, model);
  if (variance.empty() || !fit.converged) return fit;
  const std::vector<Measurement> inflated = WithModelVariance(rows, fit.work_function_difference_eV, variance);
  WorkFunctionFit again = calibration::FitWorkFunction(inflated, model);
  again.rh_percent = fit.rh_percent;
  return again;
}

}  // namespace

std::optional<PreparedRun> Prepare(const FitRequest& request, const char* command,
                                   const std::vector<std::string>& outputs,
                                   void (*extra_check)(const FitInputs&, const FitRequest&)) {
  const calibration::RunGroup group = calibration::RunGroup::World();
  const fs::path out_dir = request.output_directory;
  PreparedRun run;
  std::exception_ptr error;
  try {
    run.inputs = ReadInputs(request);
    if (extra_check) extra_check(run.inputs, request);
    if (group.is_root()) run.staging = std::make_unique<Staging>(out_dir, outputs);
    ProbeWritableFolder(CacheDirectory(request, out_dir), "the response cache", group.rank());
  } catch (...) {
    error = std::current_exception();
  }
  group.Check(error);
  run.report.output_directory = out_dir.string();
  run.report.measurements = static_cast<int>(run.inputs.table.rows.size());
  run.report.ranks = group.size();
  run.record = InputsRecord(run.inputs, request, command);
  nlohmann::json responses_record = nlohmann::json::array();
  ForwardRuns runs = Responses(run.inputs, request, out_dir, group, run.report, responses_record);
  MeanAndVariance(runs.responses, run.responses, run.variance);
  if (request.forward_model == "reduced")
    run.model = std::make_unique<calibration::ReducedChargingModel>(std::move(runs.records), std::move(runs.relaxation));
  else
    run.model = std::make_unique<calibration::LinearResponseModel>(run.responses);
  run.record["responses"] = responses_record;
  run.record["mpi_ranks"] = group.size();
  if (!group.is_root()) return std::nullopt;
  return run;
}

namespace {

// The fidelity check (fit --fidelity): the coupled DEM at the fitted Delta
// phi of every humidity, for each of its bed conditions (the mean over the
// realizations), against the forward model at every reading, in units of
// the reading's sigma. Run on rank 0.
calibration::ResultTable FidelityTable(const FitInputs& in, const FitRequest& request,
                                       const std::vector<WorkFunctionFit>& fits, const calibration::ForwardModel& model,
                                       FitReport& report, nlohmann::json& record) {
  std::vector<double> rh_col, mass_col, time_col, model_col, dem_col, sigma_col, diff_col;
  double sum2 = 0.0, worst = 0.0;
  for (const WorkFunctionFit& f : fits) {
    if (!f.converged) continue;
    std::map<BedCondition, double> longest;
    const auto rows = in.table.AtHumidity(f.rh_percent);
    for (const auto& m : rows) longest[BedCondition::Of(m)] = std::max(longest[BedCondition::Of(m)], m.time_s);
    for (const auto& [condition, until] : longest) {
      std::vector<calibration::ChargeSeries> runs;
      for (int r = 0; r < request.realizations; ++r) {
        calibration::DemBed bed = in.bed;
        bed.insertion.seed += static_cast<std::uint64_t>(r);
        ProgressBar bar("fidelity: RH " + Text(f.rh_percent) + " %, " + condition.Describe(), 1.0, request.progress);
        runs.push_back(calibration::SimulateChargeSeries(
            bed, condition, f.work_function_difference_eV, until, std::nullopt,
            [&](std::int64_t done, std::int64_t total) { bar.Update(static_cast<double>(done) / static_cast<double>(total)); }));
        bar.Finish();
      }
      for (const auto& m : rows) {
        if (BedCondition::Of(m) < condition || condition < BedCondition::Of(m)) continue;
        double dem = 0.0;
        for (const auto& run : runs) dem += ChargingResponse{run.time_s, run.q_per_m_uC_per_kg}.At(m.time_s);
        dem /= static_cast<double>(runs.size());
        const double predicted = model.Predict(f.work_function_difference_eV, m).q_per_m_uC_per_kg;
        const double d = (predicted - dem) / m.sigma_uC_per_kg;
        sum2 += d * d;
        worst = std::max(worst, std::abs(d));
        rh_col.push_back(f.rh_percent);
        mass_col.push_back(m.mass_loading_g);
        time_col.push_back(m.time_s);
        model_col.push_back(predicted);
        dem_col.push_back(dem);
        sigma_col.push_back(m.sigma_uC_per_kg);
        diff_col.push_back(d);
      }
    }
  }
  const double rms = diff_col.empty() ? Nan() : std::sqrt(sum2 / static_cast<double>(diff_col.size()));
  report.fidelity_rms_sigma = rms;
  report.fidelity_flagged = rms > 0.5;
  record["fidelity"] = {{"rms_sigma", rms},
                        {"max_abs_sigma", worst},
                        {"readings", diff_col.size()},
                        {"flagged", report.fidelity_flagged},
                        {"threshold_rms_sigma", 0.5},
                        {"what", "(forward model - coupled DEM at the fitted Delta phi) / sigma at every reading"}};
  if (report.fidelity_flagged)
    std::cerr << "tribocal: warning: the forward model differs from the coupled DEM by " << Text(rms)
              << " sigma RMS at the fitted Delta phi (above 0.5): see fidelity.csv\n";
  calibration::ResultTable t{"fidelity", {}};
  t.Number("rh_percent", "%", rh_col)
      .Number("mass_loading_g", "g", mass_col)
      .Number("time_s", "s", time_col)
      .Number("forward_model_uC_per_kg", "uC/kg", model_col)
      .Number("coupled_dem_uC_per_kg", "uC/kg", dem_col)
      .Number("sigma_uC_per_kg", "uC/kg", sigma_col)
      .Number("difference_sigma", "1", diff_col);
  return t;
}

FitReport NotRoot() {
  FitReport report;
  report.wrote_results = false;
  return report;
}

}  // namespace

void ProbeWritableFolder(const std::string& dir, const std::string& what, int rank) {
  if (dir.empty()) return;
  std::error_code ec;
  fs::create_directories(dir, ec);
  const fs::path probe = fs::path(dir) / (".probe_" + std::to_string(::getpid()) + "_" + std::to_string(rank));
  std::ofstream out(probe);
  if (ec || !out) throw InputError("--cache '" + dir + "': " + what + " cannot be written there");
  out.close();
  fs::remove(probe, ec);
}

std::string FileText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

FitReport RunFit(const FitRequest& request) {
  std::optional<PreparedRun> prepared = Prepare(request, "fit", kFitOutputs, nullptr);
  if (!prepared) return NotRoot();
  PreparedRun& run = *prepared;
  const FitInputs& in = run.inputs;
  const calibration::ForwardModel& model = *run.model;
  FitReport& report = run.report;
  nlohmann::json& record = run.record;
  Staging& staging = *run.staging;

  std::vector<WorkFunctionFit> fits;
  for (const double rh : in.table.RelativeHumidities()) {
    WorkFunctionFit f = FitOneHumidity(in.table.AtHumidity(rh), model, run.variance);
    f.rh_percent = rh;
    fits.push_back(std::move(f));
  }
  report.humidities = static_cast<int>(fits.size());
  std::vector<CurveFit> curves;
  if (fits.size() >= 2) {
    const auto points = calibration::HumidityPoints(fits);
    curves = calibration::FitHumidityCurves(points);
  }
  record["work_function_fits"] = TableRecords(FitsTable(fits));
  for (const auto& f : fits)
    if (!f.converged)
      std::cerr << "tribocal: warning: Delta phi at rh_percent " << Text(f.rh_percent)
                << (f.at_bound ? " reached the search bound (+-20 eV): check the table's units and signs"
                               : " did not converge")
                << "; it is left out of the curves\n";
  nlohmann::json curves_json = nlohmann::json::array();
  for (std::size_t k = 0; k < curves.size(); ++k) curves_json.push_back(CurveJson(curves[k], static_cast<int>(k) + 1));
  record["humidity_curves"] = curves_json;
  // The curve to use: the best form by AICc, or the monotone curve when
  // even that form fails its goodness-of-fit test.
  const auto points = calibration::HumidityPoints(fits);
  const std::optional<calibration::CurveChoice> choice = calibration::ChooseCurve(curves, points);
  if (choice && choice->best_form_fails) {
    curves.push_back(choice->curve);
    record["humidity_curves"].push_back(CurveJson(choice->curve, static_cast<int>(curves.size())));
    std::cerr << "tribocal: warning: " << choice->reason << "\n";
  }
  record["selected_curve"] = choice ? nlohmann::json(calibration::CurveFormName(choice->curve.form)) : nlohmann::json();
  record["selected_curve_reason"] = choice ? nlohmann::json(choice->reason) : nlohmann::json();
  record["best_form_fails"] = choice && choice->best_form_fails;
  record["selection"] =
      "lowest AICc (chi^2 + 2k + 2k(k+1)/(n-k-1)) among converged fits, when it passes the goodness-of-fit test "
      "(p >= 0.01 for chi^2 against the per-humidity standard errors), else the monotone curve; forms with n <= k + 1 "
      "humidities have no AICc and are not selected";

  std::vector<calibration::ResultTable> tables = {FitsTable(fits), ResidualsTable(fits),
                                                  PredictedCurvesTable(in.table, fits, run.responses)};
  if (!curves.empty()) {
    tables.push_back(CurvesTable(curves));
    tables.push_back(CurveGridTable(curves));
  }
  for (const auto& t : tables) WriteText(staging.File(t.name + ".csv"), t.FormatCsv());
  if (!curves.empty()) {
    tables.push_back(CurveParametersTable(curves));
    tables.push_back(CurveCovarianceTable(curves));
  }
  tables.push_back(ResponsesTable(run.responses));
  if (request.fidelity) {
    const calibration::ResultTable t = FidelityTable(in, request, fits, model, report, record);
    WriteText(staging.File(t.name + ".csv"), t.FormatCsv());
    tables.push_back(t);
  }
  if (choice) {
    const auto rhs = in.table.RelativeHumidities();
    WriteText(staging.File("humidity_curve.toml"),
              HumidityCurveToml(choice->curve, rhs.front(), rhs.back(), request.table_path, choice->reason));
    report.selected_curve = calibration::CurveFormName(choice->curve.form);
    report.best_form_fails = choice->best_form_fails;
  }
  report.curves = static_cast<int>(curves.size());
  WriteText(staging.File("fit.json"), JsonText(record));
  calibration::WriteResultsHdf5(staging.File("fit.h5").string(), InputAttributes(record), tables);
  const fs::path png = staging.File("fit.png");
  const fs::path curves_png = staging.File("q_per_m.png");
  if (request.plot) {
    const auto rhs = in.table.RelativeHumidities();
    PlotFit(png.parent_path(), curves, choice ? std::optional<CurveChoice>(*choice) : std::nullopt, rhs.front(),
            rhs.back(), png);
    PlotCurves(png.parent_path(), in.table, curves_png);
  }
  staging.Commit();
  return report;
}

namespace {
// A --holdout-mass names a table's mass loading when they agree to 1e-9 (relative, or absolute below 1 g).
bool SameMass(double a, double b) { return std::abs(a - b) <= 1e-9 * std::max(1.0, std::abs(b)); }

bool IsHeldOut(const FitRequest& request, double m) {
  return std::any_of(request.holdout_mass_g.begin(), request.holdout_mass_g.end(),
                     [&](double h) { return SameMass(m, h); });
}

// The held-out mass loadings must be some, not all, of the table's at every humidity.
void CheckHoldout(const FitInputs& in, const FitRequest& request) {
  const auto masses = in.table.MassLoadings();
  if (request.holdout_mass_g.empty()) throw ConfigError("validate: give at least one --holdout-mass");
  auto is_held_out = [&](double m) { return IsHeldOut(request, m); };
  for (const double h : request.holdout_mass_g) {
    if (std::none_of(masses.begin(), masses.end(), [&](double m) { return SameMass(m, h); })) {
      std::string list;
      for (const double m : masses) list += (list.empty() ? "" : ", ") + Text(m);
      throw ConfigError("--holdout-mass " + Text(h) + ": not a mass loading of " + request.table_path +
                        " (it has " + list + ")");
    }
  }
  for (const double rh : in.table.RelativeHumidities()) {
    const auto rows = in.table.AtHumidity(rh);
    if (std::all_of(rows.begin(), rows.end(), [&](const Measurement& m) { return is_held_out(m.mass_loading_g); }))
      throw ConfigError("--holdout-mass: at rh_percent " + Text(rh) + " every reading of " + request.table_path +
                        " is held out, so nothing is left to fit Delta phi there");
  }
}

}  // namespace

FitReport RunValidate(const FitRequest& request) {
  std::optional<PreparedRun> prepared = Prepare(request, "validate", kValidateOutputs, CheckHoldout);
  if (!prepared) return NotRoot();
  PreparedRun& run = *prepared;
  const FitInputs& in = run.inputs;
  const calibration::ForwardModel& model = *run.model;
  FitReport& report = run.report;
  nlohmann::json& record = run.record;
  Staging& staging = *run.staging;
  record["holdout_mass_g"] = request.holdout_mass_g;
  auto is_held_out = [&](double m) { return IsHeldOut(request, m); };

  // Columns of validation.csv (per held-out reading) and validation_summary.csv.
  std::vector<double> r_line, r_rh, r_mass, r_time, r_measured, r_predicted, r_sigma, r_error, r_normalized;
  std::vector<double> s_rh, s_mass, s_n, s_fit_n, s_phi, s_se, s_rms, s_nrms, s_nmax;
  double total_sq = 0.0;
  int total_n = 0;
  for (const double rh : in.table.RelativeHumidities()) {
    std::vector<Measurement> fit_rows, held;
    for (const auto& m : in.table.AtHumidity(rh)) (is_held_out(m.mass_loading_g) ? held : fit_rows).push_back(m);
    const WorkFunctionFit fit = FitOneHumidity(fit_rows, model, run.variance);
    ++report.humidities;
    std::map<double, std::vector<double>> errors;  // per held-out mass: (predicted - measured) / sigma
    std::map<double, double> squares;               // per held-out mass: sum of (predicted - measured)^2
    for (const auto& m : held) {
      const double predicted = model.Predict(fit.work_function_difference_eV, m).q_per_m_uC_per_kg;
      const double e = predicted - m.q_per_m_uC_per_kg;
      errors[m.mass_loading_g].push_back(e / m.sigma_uC_per_kg);
      squares[m.mass_loading_g] += e * e;
      r_line.push_back(m.line);
      r_rh.push_back(rh);
      r_mass.push_back(m.mass_loading_g);
      r_time.push_back(m.time_s);
      r_measured.push_back(m.q_per_m_uC_per_kg);
      r_predicted.push_back(predicted);
      r_sigma.push_back(m.sigma_uC_per_kg);
      r_error.push_back(e);
      r_normalized.push_back(e / m.sigma_uC_per_kg);
    }
    for (const auto& [mass, normalized] : errors) {
      double nsq = 0.0, nmax = 0.0;
      for (const double z : normalized) {
        nsq += z * z;
        nmax = std::max(nmax, std::abs(z));
      }
      const double sq = squares[mass];
      const auto n = static_cast<double>(normalized.size());
      total_sq += sq;
      total_n += static_cast<int>(normalized.size());
      s_rh.push_back(rh);
      s_mass.push_back(mass);
      s_n.push_back(n);
      s_fit_n.push_back(fit.num_points);
      s_phi.push_back(fit.work_function_difference_eV);
      s_se.push_back(fit.standard_error_eV);
      s_rms.push_back(std::sqrt(sq / n));
      s_nrms.push_back(std::sqrt(nsq / n));
      s_nmax.push_back(nmax);
    }
  }
  report.validation_rms_uC_per_kg = total_n > 0 ? std::sqrt(total_sq / total_n) : Nan();
  record["rms_error_uC_per_kg"] = report.validation_rms_uC_per_kg;
  calibration::ResultTable rows{"validation", {}}, summary{"validation_summary", {}};
  rows.Number("line", "1", r_line)
      .Number("rh_percent", "%", r_rh)
      .Number("mass_loading_g", "g", r_mass)
      .Number("time_s", "s", r_time)
      .Number("measured_uC_per_kg", "uC/kg", r_measured)
      .Number("predicted_uC_per_kg", "uC/kg", r_predicted)
      .Number("sigma_uC_per_kg", "uC/kg", r_sigma)
      .Number("error_uC_per_kg", "uC/kg", r_error)
      .Number("normalized_error", "1", r_normalized);
  summary.Number("rh_percent", "%", s_rh)
      .Number("mass_loading_g", "g", s_mass)
      .Number("num_points", "1", s_n)
      .Number("fit_points", "1", s_fit_n)
      .Number("fitted_work_function_difference_eV", "eV", s_phi)
      .Number("standard_error_eV", "eV", s_se)
      .Number("rms_error_uC_per_kg", "uC/kg", s_rms)
      .Number("rms_normalized_error", "1", s_nrms)
      .Number("max_abs_normalized_error", "1", s_nmax);
  record["conditions"] = TableRecords(summary);
  WriteText(staging.File("validation.csv"), rows.FormatCsv());
  WriteText(staging.File("validation_summary.csv"), summary.FormatCsv());
  calibration::WriteResultsHdf5(staging.File("validation.h5").string(), InputAttributes(record),
                                {rows, summary, ResponsesTable(run.responses)});
  WriteText(staging.File("validation.json"), JsonText(record));
  const fs::path png = staging.File("validation.png");
  if (request.plot) {
    const fs::path script = png.parent_path() / "validation.gnuplot";
    {
      std::ofstream g(script);
      g << "set terminal pngcairo size 900,600 noenhanced\nset output '" << png.string() << "'\n"
        << "set datafile separator ','\nset datafile columnheaders\nset grid\n"
        << "set title 'tribocal validate: held-out mass loadings'\n"
        << "set xlabel 'measured q/m [uC/kg]'\nset ylabel 'predicted q/m [uC/kg]'\nset key outside right top\n"
        << "plot '" << (png.parent_path() / "validation.csv").string()
        << "' using 'measured_uC_per_kg':'predicted_uC_per_kg' with points pt 7 title 'held-out readings', x with lines dt 2 title 'predicted = measured'\n";
    }
    RunGnuplot(script, png, "validation.png");
  }
  staging.Commit();
  return report;
}

}  // namespace tribo::app
