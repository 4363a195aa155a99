// The result files of fit, validate and diagnose: names, table layouts and
// JSON records, and the reader of a fit's results file (result_schema.hpp).
#include "tribo/calibration/result_schema.hpp"

#include <cmath>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "json_text.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

using detail::NumberOrNull;
using nlohmann::json;

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

std::string Text(double value) { return RoundTripText(value); }

// The values of one column, a row's value each.
template <class Row, class Get>
std::vector<double> Numbers(const std::vector<Row>& rows, Get get) {
  std::vector<double> out;
  out.reserve(rows.size());
  for (const Row& r : rows) out.push_back(static_cast<double>(get(r)));
  return out;
}

// ----- What every calibration records: its inputs and its bed runs -------------------

json InputsRecord(const PreparedCalibration& run, const std::string& command) {
  const CalibrationInputs& in = run.inputs;
  const CalibrationRequest& request = run.request;
  json runs = json::array();
  for (const ForwardRunRecord& r : run.forward.runs)
    runs.push_back({{"mass_loading_g", r.condition.mass_loading_g},
                    {"frequency_hz", r.condition.frequency_hz > 0 ? json(r.condition.frequency_hz) : json()},
                    {"amplitude_mm", r.condition.amplitude_mm > 0 ? json(r.condition.amplitude_mm) : json()},
                    {"spheres", r.spheres},
                    {"insertion_seed", r.insertion_seed},
                    {"simulated_to_experiment_time_s", r.simulated_to_experiment_time_s},
                    {"from_cache", r.from_cache},
                    {"rank", r.rank},
                    {"cache_file", r.cache_file.empty() ? json() : json(r.cache_file)},
                    {"record_file", r.record_file.empty() ? json() : json(r.record_file)},
                    {"relaxation_record_file",
                     r.relaxation_record_file.empty() ? json() : json(r.relaxation_record_file)}});
  std::string unused = "none";
  if (!in.table.unused_columns.empty()) {
    unused.clear();
    for (const auto& c : in.table.unused_columns) unused += (unused.empty() ? "" : ", ") + c;
    unused += ": read and checked, not used by the models";
  }
  return {{"command", "tribocal " + command},
          {"table", request.table_path},
          {"table_comments", in.table.comments},
          {"sigma_source", in.table.sigma_source},
          {"table_dialect", in.table.dialect.empty() ? std::string("comma-separated") : in.table.dialect},
          {"unused_columns", unused},
          {"table_text", in.table_text},
          {"config", request.config_path},
          {"config_text", in.config.source_text},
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
                                 : "none (one packing)"},
          {"responses", runs},
          {"mpi_ranks", run.mpi_ranks}};
}

// The record as HDF5 root attributes (its tables left out: they are the file's groups).
ResultAttributes InputAttributes(const json& record) {
  ResultAttributes a;
  for (const auto& [key, value] : record.items()) {
    if (key == "responses" || key == "work_function_fits" || key == "humidity_curves" || key == "conditions" ||
        key == "baseline" || key == "candidates")
      continue;
    a.emplace_back("tribocal." + key, value.is_string() ? value.get<std::string>() : value.dump());
  }
  return a;
}

// A result table as JSON records, one object per row (NaN as null).
json TableRecords(const ResultTable& t) {
  json rows = json::array();
  for (std::size_t r = 0; r < t.rows(); ++r) {
    json row = json::object();
    for (const auto& c : t.columns) {
      if (!c.texts.empty()) row[c.name] = c.texts[r];
      else row[c.name] = NumberOrNull(c.numbers[r]);
    }
    rows.push_back(row);
  }
  return rows;
}

// The simulated responses (HDF5 only; the cache holds them as CSV).
ResultTable ResponsesTable(const std::map<BedCondition, ChargingResponse>& responses) {
  std::vector<double> bed, mass, frequency, amplitude, time, q;
  int k = 0;
  for (const auto& [condition, r] : responses) {
    for (std::size_t j = 0; j < r.time_s.size(); ++j) {
      bed.push_back(k);
      mass.push_back(condition.mass_loading_g);
      frequency.push_back(condition.frequency_hz > 0 ? condition.frequency_hz : kNan);
      amplitude.push_back(condition.amplitude_mm > 0 ? condition.amplitude_mm : kNan);
      time.push_back(r.time_s[j]);
      q.push_back(r.q_per_m_uC_per_kg_per_eV[j]);
    }
    ++k;
  }
  ResultTable t{"responses", {}};
  t.Number("bed", "1", bed)
      .Number("mass_loading_g", "g", mass)
      .Number("frequency_hz", "Hz (NaN: the config's)", frequency)
      .Number("amplitude_mm", "mm (NaN: the config's)", amplitude)
      .Number("experiment_time_s", "s", time)
      .Number("q_per_m_uC_per_kg_per_eV", "uC/kg/eV", q);
  return t;
}

// ----- The fidelity check, as fit and diagnose both write it ---------------------------

ResultTable FidelityTable(const FidelityCheck& check, const std::string& name, const std::string& model_column) {
  using R = FidelityReading;
  const auto& rows = check.readings;
  ResultTable t{name, {}};
  t.Number("rh_percent", "%", Numbers(rows, [](const R& r) { return r.rh_percent; }))
      .Number("mass_loading_g", "g", Numbers(rows, [](const R& r) { return r.mass_loading_g; }))
      .Number("time_s", "s", Numbers(rows, [](const R& r) { return r.time_s; }))
      .Number(model_column, "uC/kg", Numbers(rows, [](const R& r) { return r.model_uC_per_kg; }))
      .Number("coupled_dem_uC_per_kg", "uC/kg", Numbers(rows, [](const R& r) { return r.dem_uC_per_kg; }))
      .Number("sigma_uC_per_kg", "uC/kg", Numbers(rows, [](const R& r) { return r.sigma_uC_per_kg; }))
      .Number("difference_sigma", "1", Numbers(rows, [](const R& r) { return r.difference_sigma; }));
  return t;
}

json FidelityRecord(const FidelityCheck& check, double rms_sigma, const std::string& what) {
  return {{"rms_sigma", rms_sigma},
          {"max_abs_sigma", check.max_abs_sigma},
          {"readings", check.readings.size()},
          {"flagged", check.flagged},
          {"threshold_rms_sigma", check.threshold_rms_sigma},
          {"what", what}};
}

// ----- fit ---------------------------------------------------------------------------

ResultTable FitsTable(const std::vector<WorkFunctionFit>& fits) {
  using F = WorkFunctionFit;
  ResultTable t{"work_function_fit", {}};
  t.Number("rh_percent", "%", Numbers(fits, [](const F& f) { return f.rh_percent; }))
      .Number("work_function_difference_eV", "eV", Numbers(fits, [](const F& f) { return f.work_function_difference_eV; }))
      .Number("standard_error_eV", "eV", Numbers(fits, [](const F& f) { return f.standard_error_eV; }))
      .Number("chi2", "1", Numbers(fits, [](const F& f) { return f.chi2; }))
      .Number("num_points", "1", Numbers(fits, [](const F& f) { return f.num_points; }))
      .Number("reduced_chi2", "1", Numbers(fits, [](const F& f) { return f.reduced_chi2(); }))
      .Number("converged", "1", Numbers(fits, [](const F& f) { return f.converged ? 1.0 : 0.0; }))
      .Number("at_bound", "1", Numbers(fits, [](const F& f) { return f.at_bound ? 1.0 : 0.0; }));
  return t;
}

ResultTable ResidualsTable(const std::vector<WorkFunctionFit>& fits) {
  struct Row {
    double rh;
    PointResidual r;
  };
  std::vector<Row> rows;
  for (const auto& f : fits)
    for (const auto& r : f.residuals) rows.push_back({f.rh_percent, r});
  ResultTable t{"residuals", {}};
  t.Number("line", "1", Numbers(rows, [](const Row& x) { return x.r.line; }))
      .Number("rh_percent", "%", Numbers(rows, [](const Row& x) { return x.rh; }))
      .Number("mass_loading_g", "g", Numbers(rows, [](const Row& x) { return x.r.mass_loading_g; }))
      .Number("time_s", "s", Numbers(rows, [](const Row& x) { return x.r.time_s; }))
      .Number("measured_uC_per_kg", "uC/kg", Numbers(rows, [](const Row& x) { return x.r.measured_uC_per_kg; }))
      .Number("predicted_uC_per_kg", "uC/kg", Numbers(rows, [](const Row& x) { return x.r.predicted_uC_per_kg; }))
      .Number("sigma_uC_per_kg", "uC/kg", Numbers(rows, [](const Row& x) { return x.r.sigma_uC_per_kg; }))
      .Number("normalized_residual", "1", Numbers(rows, [](const Row& x) { return x.r.normalized(); }));
  return t;
}

// q/m(t) the fit predicts for every (humidity, bed condition) of the table,
// at the simulated samples up to the condition's longest reading there.
ResultTable PredictedCurvesTable(const ExperimentTable& table, const std::vector<WorkFunctionFit>& fits,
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
  ResultTable t{"predicted_curves", {}};
  t.Number("rh_percent", "%", rh)
      .Number("mass_loading_g", "g", mass)
      .Number("time_s", "s", time)
      .Number("predicted_uC_per_kg", "uC/kg", q);
  return t;
}

std::vector<std::string> ParameterNames(const CurveFit& c) {
  return CurveParameterNames(c.form, c.parameters.size() / 2);
}

json CurveRecord(const CurveFit& c, int rank) {
  json parameters = json::object(), errors = json::object();
  const auto names = ParameterNames(c);
  for (std::size_t k = 0; k < names.size(); ++k) {
    parameters[names[k]] = c.parameters[k];
    errors[names[k]] = NumberOrNull(c.standard_errors[k]);
  }
  json cov = json::array();
  const std::size_t n = c.parameters.size();
  for (std::size_t i = 0; i < n && c.covariance.size() == n * n; ++i) {
    json row = json::array();
    for (std::size_t j = 0; j < n; ++j) row.push_back(NumberOrNull(c.covariance[i * n + j]));
    cov.push_back(row);
  }
  return {{"rank", rank},
          {"form", CurveFormName(c.form)},
          {"parameters", parameters},
          {"standard_errors", errors},
          {"covariance", cov},
          {"reduced_chi2", NumberOrNull(c.reduced_chi2())},
          {"p_value", NumberOrNull(c.p_value)},
          {"chi2", c.chi2},
          {"aicc", c.aicc_defined ? json(c.aicc) : json()},
          {"bic", NumberOrNull(c.bic)},
          {"leave_one_out_rms_eV", c.leave_one_out_defined ? json(c.leave_one_out_rms_eV) : json()},
          {"converged", c.converged},
          {"at_bound", c.at_bound}};
}

ResultTable CurvesTable(const std::vector<CurveFit>& curves) {
  std::vector<double> rank;
  std::vector<std::string> form, parameters;
  for (const auto& c : curves) {
    const auto names = ParameterNames(c);
    std::string params;
    for (std::size_t j = 0; j < names.size(); ++j)
      params += (j ? "; " : "") + names[j] + "=" + Text(c.parameters[j]) + " +- " + Text(c.standard_errors[j]);
    rank.push_back(static_cast<double>(rank.size() + 1));
    form.push_back(CurveFormName(c.form));
    parameters.push_back(params);
  }
  using C = CurveFit;
  ResultTable t{"humidity_curves", {}};
  t.Number("rank", "1", rank)
      .Text("form", form)
      .Number("num_parameters", "1", Numbers(curves, [](const C& c) { return c.num_parameters; }))
      .Number("chi2", "1", Numbers(curves, [](const C& c) { return c.chi2; }))
      .Number("reduced_chi2", "1", Numbers(curves, [](const C& c) { return c.reduced_chi2(); }))
      .Number("p_value", "1", Numbers(curves, [](const C& c) { return c.p_value; }))
      .Number("aicc", "1", Numbers(curves, [](const C& c) { return c.aicc_defined ? c.aicc : kNan; }))
      .Number("bic", "1", Numbers(curves, [](const C& c) { return c.bic; }))
      .Number("leave_one_out_rms_eV", "eV",
              Numbers(curves, [](const C& c) { return c.leave_one_out_defined ? c.leave_one_out_rms_eV : kNan; }))
      .Number("converged", "1", Numbers(curves, [](const C& c) { return c.converged ? 1.0 : 0.0; }))
      .Text("parameters", parameters);
  return t;
}

// Every curve's parameters and their covariance, one row per pair (what
// ReadFitCurve reads back to draw a curve's band).
ResultTable CurveParametersTable(const std::vector<CurveFit>& curves) {
  std::vector<std::string> form, name;
  std::vector<double> value, se;
  for (const auto& c : curves) {
    const auto names = ParameterNames(c);
    for (std::size_t j = 0; j < names.size(); ++j) {
      form.push_back(CurveFormName(c.form));
      name.push_back(names[j]);
      value.push_back(c.parameters[j]);
      se.push_back(c.standard_errors[j]);
    }
  }
  ResultTable t{"curve_parameters", {}};
  t.Text("form", form).Text("parameter", name).Number("value", "the unit in the parameter's name", value)
      .Number("standard_error", "the unit in the parameter's name", se);
  return t;
}

ResultTable CurveCovarianceTable(const std::vector<CurveFit>& curves) {
  std::vector<std::string> form, row, column;
  std::vector<double> cov;
  for (const auto& c : curves) {
    const auto names = ParameterNames(c);
    const std::size_t n = names.size();
    if (c.covariance.size() != n * n) continue;
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = 0; j < n; ++j) {
        form.push_back(CurveFormName(c.form));
        row.push_back(names[i]);
        column.push_back(names[j]);
        cov.push_back(c.covariance[i * n + j]);
      }
  }
  ResultTable t{"curve_covariance", {}};
  t.Text("form", form).Text("row_parameter", row).Text("column_parameter", column)
      .Number("covariance", "the product of the two parameters' units", cov);
  return t;
}

// Delta phi of every fitted form on a 1 % grid over 0-100 % RH.
ResultTable CurveGridTable(const std::vector<CurveFit>& curves) {
  ResultTable t{"delta_phi_curve", {}};
  std::vector<double> rh;
  for (int x = 0; x <= 100; ++x) rh.push_back(x);
  t.Number("rh_percent", "%", rh);
  for (const auto& c : curves) {
    std::vector<double> phi;
    for (double x : rh) phi.push_back(c.Evaluate(x));
    t.Number("delta_phi_" + CurveFormName(c.form) + "_eV", "eV", phi);
  }
  return t;
}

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
  return "# Delta phi(RH) fitted by tribocal fit to " + source + ": the " + CurveFormName(c.form) + " curve (" + why +
         "), tabulated over the table's humidities.\n# Paste into a `tribocal simulate` config.\n"
         "[charging.humidity_curve]\nrh_percent = [" + rh.str() + "]\nwork_function_difference_eV = [" + phi.str() +
         "]\n";
}

// ----- diagnose ----------------------------------------------------------------------

json CandidateRecord(const CandidateFit& c, double baseline_aicc) {
  json params = json::array();
  for (const auto& p : c.parameters)
    params.push_back({{"mechanism", p.mechanism},
                      {"name", p.name},
                      {"rh_percent", NumberOrNull(p.rh_percent)},
                      {"value", p.value},
                      {"standard_error", NumberOrNull(p.standard_error)},
                      {"log10_standard_error", NumberOrNull(p.log10_standard_error)},
                      {"range", {p.lower, p.upper}},
                      {"at_bound", p.at_bound},
                      {"no_effect", p.no_effect},
                      {"error_from_profile", p.from_profile},
                      {"range_2se", {NumberOrNull(p.range_2se_lower), NumberOrNull(p.range_2se_upper)}},
                      {"range_2se_open", {p.range_open_lower, p.range_open_upper}},
                      {"profile_widening", p.profile_widening}});
  json phi = json::array();
  for (std::size_t h = 0; h < c.rh_percent.size(); ++h)
    phi.push_back({{"rh_percent", c.rh_percent[h]},
                   {"delta_phi_eV", NumberOrNull(c.delta_phi_eV[h])},
                   {"standard_error_eV", NumberOrNull(c.delta_phi_se_eV[h])}});
  json cov = json::array();
  const std::size_t n = c.covariance_names.size();
  for (std::size_t i = 0; i < n; ++i) {
    json row = json::array();
    for (std::size_t j = 0; j < n; ++j) row.push_back(NumberOrNull(c.covariance[i * n + j]));
    cov.push_back(row);
  }
  return {{"name", c.name},
          {"kind", c.kind},
          {"mechanisms", c.mechanisms},
          {"chi2", c.chi2},
          {"readings", c.readings},
          {"fitted", c.fitted},
          {"reduced_chi2", NumberOrNull(c.reduced_chi2())},
          {"p_value", c.p_value},
          {"aicc", NumberOrNull(c.aicc)},
          {"delta_aicc_to_baseline", NumberOrNull(c.aicc - baseline_aicc)},
          {"bic", c.bic},
          {"lrt_p_value", c.lrt_p_value},
          {"f_test_p_value", c.f_p_value},
          {"held_out_rms_sigma", NumberOrNull(c.held_out_rms_sigma)},
          {"errors_from_dem", c.errors_from_dem},
          {"delta_phi", phi},
          {"parameters", params},
          {"covariance_names", c.covariance_names},
          {"covariance", cov},
          {"covariance_units", "products of the quantities' units (eV, the parameter's unit, log10 for log-scale ones)"}};
}

// The baseline and every candidate, the baseline first.
std::vector<const CandidateFit*> BaselineAndCandidates(const DiagnosisReport& r) {
  std::vector<const CandidateFit*> all{&r.baseline};
  for (const auto& c : r.candidates) all.push_back(&c);
  return all;
}

ResultTable CandidatesTable(const DiagnosisReport& r) {
  using C = const CandidateFit*;
  const std::vector<C> all = BaselineAndCandidates(r);
  std::vector<std::string> name;
  for (const C c : all) name.push_back(c->name);
  const double baseline_aicc = r.baseline.aicc;
  ResultTable t{"candidates", {}};
  t.Text("candidate", name)
      .Number("chi2", "1", Numbers(all, [](C c) { return c->chi2; }))
      .Number("readings", "1", Numbers(all, [](C c) { return c->readings; }))
      .Number("fitted_parameters", "1", Numbers(all, [](C c) { return c->fitted; }))
      .Number("reduced_chi2", "1", Numbers(all, [](C c) { return c->reduced_chi2(); }))
      .Number("p_value", "1", Numbers(all, [](C c) { return c->p_value; }))
      .Number("aicc", "1", Numbers(all, [](C c) { return c->aicc; }))
      .Number("delta_aicc_to_baseline", "1", Numbers(all, [&](C c) { return c->aicc - baseline_aicc; }))
      .Number("bic", "1", Numbers(all, [](C c) { return c->bic; }))
      .Number("lrt_p_value", "1", Numbers(all, [](C c) { return c->lrt_p_value; }))
      .Number("f_test_p_value", "1", Numbers(all, [](C c) { return c->f_p_value; }))
      .Number("held_out_rms_sigma", "1", Numbers(all, [](C c) { return c->held_out_rms_sigma; }));
  return t;
}

// Every fitted quantity of the baseline and the candidates: Delta phi per
// humidity (range +-20 eV, never on its bound here) and each mechanism parameter.
ResultTable ParametersTable(const DiagnosisReport& r) {
  struct Row {
    std::string candidate, mechanism, name;
    double rh, value, se, lse, lower, upper, at_bound, r2lo, r2hi;
  };
  std::vector<Row> rows;
  for (const CandidateFit* c : BaselineAndCandidates(r)) {
    for (std::size_t h = 0; h < c->rh_percent.size(); ++h)
      rows.push_back({c->name, "", "delta_phi_eV", c->rh_percent[h], c->delta_phi_eV[h], c->delta_phi_se_eV[h], kNan,
                      -20.0, 20.0, 0.0, kNan, kNan});
    for (const auto& p : c->parameters)
      rows.push_back({c->name, p.mechanism, p.name, p.rh_percent, p.value, p.standard_error, p.log10_standard_error,
                      p.lower, p.upper, p.at_bound ? 1.0 : 0.0, p.range_2se_lower, p.range_2se_upper});
  }
  std::vector<std::string> candidate, mechanism, name;
  for (const Row& x : rows) {
    candidate.push_back(x.candidate);
    mechanism.push_back(x.mechanism);
    name.push_back(x.name);
  }
  const std::string unit = "the unit in the parameter's name";
  ResultTable t{"parameters", {}};
  t.Text("candidate", candidate)
      .Text("mechanism", mechanism)
      .Text("parameter", name)
      .Number("rh_percent", "%", Numbers(rows, [](const Row& x) { return x.rh; }))
      .Number("value", unit, Numbers(rows, [](const Row& x) { return x.value; }))
      .Number("standard_error", unit, Numbers(rows, [](const Row& x) { return x.se; }))
      .Number("log10_standard_error", "1", Numbers(rows, [](const Row& x) { return x.lse; }))
      .Number("lower", unit, Numbers(rows, [](const Row& x) { return x.lower; }))
      .Number("upper", unit, Numbers(rows, [](const Row& x) { return x.upper; }))
      .Number("at_bound", "1", Numbers(rows, [](const Row& x) { return x.at_bound; }))
      .Number("profile_2se_lower", unit, Numbers(rows, [](const Row& x) { return x.r2lo; }))
      .Number("profile_2se_upper", unit, Numbers(rows, [](const Row& x) { return x.r2hi; }));
  return t;
}

ResultTable ReadingsTable(const ExperimentTable& table, const DiagnosisReport& r) {
  const CandidateFit* c = r.chosen >= 0 ? &r.candidates[static_cast<std::size_t>(r.chosen)]
                                        : (r.candidates.empty() ? nullptr : &r.candidates.front());
  std::vector<double> chosen;
  for (std::size_t i = 0; i < table.rows.size(); ++i) chosen.push_back(c ? c->predicted_uC_per_kg[i] : kNan);
  using M = Measurement;
  const auto& rows = table.rows;
  ResultTable t{"readings", {}};
  t.Number("rh_percent", "%", Numbers(rows, [](const M& m) { return m.rh_percent; }))
      .Number("mass_loading_g", "g", Numbers(rows, [](const M& m) { return m.mass_loading_g; }))
      .Number("time_s", "s", Numbers(rows, [](const M& m) { return m.time_s; }))
      .Number("measured_uC_per_kg", "uC/kg", Numbers(rows, [](const M& m) { return m.q_per_m_uC_per_kg; }))
      .Number("sigma_uC_per_kg", "uC/kg", Numbers(rows, [](const M& m) { return m.sigma_uC_per_kg; }));
  // The sigma the diagnosis weighed each reading by, and whether it was set aside.
  if (r.weights.sigma_uC_per_kg.size() == rows.size()) t.Number("sigma_weighed_uC_per_kg", "uC/kg", r.weights.sigma_uC_per_kg);
  if (r.weights.weighed.size() == rows.size())
    t.Number("weighed", "1", Numbers(r.weights.weighed, [](char w) { return w ? 1.0 : 0.0; }));
  t.Number("baseline_uC_per_kg", "uC/kg", r.baseline.predicted_uC_per_kg)
      .Number(r.chosen >= 0 ? "chosen_uC_per_kg" : "best_candidate_uC_per_kg", "uC/kg", chosen);
  return t;
}

ResultTable ResidualMapTable(const DiagnosisReport& r) {
  using C = ResidualCell;
  const auto& cells = r.residual_map;
  std::vector<std::string> phase;
  for (const C& c : cells) phase.push_back(c.phase);
  ResultTable t{"residual_map", {}};
  t.Number("rh_percent", "%", Numbers(cells, [](const C& c) { return c.rh_percent; }))
      .Number("mass_loading_g", "g", Numbers(cells, [](const C& c) { return c.mass_loading_g; }))
      .Text("phase", phase)
      .Number("readings", "1", Numbers(cells, [](const C& c) { return c.readings; }))
      .Number("mean_standardized_residual", "1", Numbers(cells, [](const C& c) { return c.mean_sigma; }))
      .Number("mean_relative_magnitude_difference", "1", Numbers(cells, [](const C& c) { return c.mean_relative; }))
      .Number("z", "1", Numbers(cells, [](const C& c) { return c.z; }));
  return t;
}

ResultTable StructureTable(const DiagnosisReport& r) {
  std::vector<std::string> name, meaning;
  for (const auto& s : r.structure) {
    name.push_back(s.name);
    meaning.push_back(s.meaning);
  }
  using S = StructureTest;
  ResultTable t{"structure_tests", {}};
  t.Text("test", name)
      .Number("statistic", "1", Numbers(r.structure, [](const S& s) { return s.statistic; }))
      .Number("p_value", "1", Numbers(r.structure, [](const S& s) { return s.p_value; }))
      .Text("meaning", meaning);
  return t;
}

// ----- reading a fit's results file back ---------------------------------------------

const ResultTable& NeedTable(const ResultsFile& file, const std::string& name, const std::string& path) {
  const ResultTable* t = file.Table(name);
  if (!t)
    throw InputError(path + ": no /" + name +
                     " table (a results file of `tribocal fit` with curves fitted to at least 2 humidities is needed)");
  return *t;
}

const ResultColumn& NeedColumn(const ResultTable& t, const std::string& name, const std::string& path) {
  const ResultColumn* c = t.Column(name);
  if (!c) throw InputError(path + ": /" + t.name + " has no column " + name);
  return *c;
}

std::string Attribute(const ResultsFile& file, const std::string& name) {
  const std::string* v = file.Attribute("tribocal." + name);
  return v ? *v : std::string();
}

}  // namespace

const std::vector<std::string>& FitOutputNames() {
  static const std::vector<std::string> names = {
      "work_function_fit.csv", "residuals.csv", "predicted_curves.csv", "humidity_curves.csv", "delta_phi_curve.csv",
      "humidity_curve.toml",   "fit.json",      "fit.h5",               "fit.png",             "q_per_m.png",
      "fidelity.csv"};
  return names;
}

const std::vector<std::string>& ValidateOutputNames() {
  static const std::vector<std::string> names = {"validation.csv", "validation_summary.csv", "validation.json",
                                                 "validation.h5", "validation.png"};
  return names;
}

const std::vector<std::string>& DiagnoseOutputNames() {
  static const std::vector<std::string> names = {
      "diagnosis.txt", "diagnosis.json", "diagnosis.h5", "candidates.csv", "readings.csv",
      "fidelity.csv",  "residual_map.png", "q_per_m.png", "ranking.png",  "parameters.png"};
  return names;
}

ResultFiles FitResultFiles(const PreparedCalibration& run, const DeltaPhiFit& fit,
                           const std::optional<FidelityCheck>& fidelity) {
  json record = InputsRecord(run, "fit");
  record["work_function_fits"] = TableRecords(FitsTable(fit.fits));
  json curves = json::array();
  for (std::size_t k = 0; k < fit.curves.size(); ++k) curves.push_back(CurveRecord(fit.curves[k], static_cast<int>(k) + 1));
  record["humidity_curves"] = curves;
  const auto& choice = fit.choice;
  record["selected_curve"] = choice ? json(CurveFormName(choice->curve.form)) : json();
  record["selected_curve_reason"] = choice ? json(choice->reason) : json();
  record["choice_criterion"] = choice ? json(choice->criterion) : json();
  record["no_form_passes"] = choice && choice->no_form_passes;
  record["selection"] =
      "among the converged forms that pass the goodness-of-fit test (p >= 0.01 for chi^2 against the per-humidity "
      "standard errors, n - k degrees of freedom; a form with n = k cannot be tested), the fewest parameters k, then "
      "the lowest BIC (chi^2 + k ln n); the monotone curve when none passes; none when no form can be tested. The "
      "forms are listed by AICc (chi^2 + 2k + 2k(k+1)/(n-k-1), defined for n > k + 1)";

  ResultFiles files;
  std::vector<ResultTable> tables = {FitsTable(fit.fits), ResidualsTable(fit.fits),
                                     PredictedCurvesTable(run.inputs.table, fit.fits, run.forward.responses)};
  if (!fit.curves.empty()) {
    tables.push_back(CurvesTable(fit.curves));
    tables.push_back(CurveGridTable(fit.curves));
  }
  for (const auto& t : tables) files.texts.emplace_back(t.name + ".csv", t.FormatCsv());
  if (!fit.curves.empty()) {
    tables.push_back(CurveParametersTable(fit.curves));
    tables.push_back(CurveCovarianceTable(fit.curves));
  }
  tables.push_back(ResponsesTable(run.forward.responses));
  if (fidelity) {
    record["fidelity"] = FidelityRecord(
        *fidelity, fidelity->rms_sigma,
        "(forward model - coupled DEM at the fitted Delta phi) / sigma at every reading");
    tables.push_back(FidelityTable(*fidelity, "fidelity", "forward_model_uC_per_kg"));
    files.texts.emplace_back("fidelity.csv", tables.back().FormatCsv());
  }
  if (choice) {
    const auto rhs = run.inputs.table.RelativeHumidities();
    files.texts.emplace_back("humidity_curve.toml", HumidityCurveToml(choice->curve, rhs.front(), rhs.back(),
                                                                      run.request.table_path, choice->reason));
  }
  files.texts.emplace_back("fit.json", detail::JsonText(record));
  files.hdf5_name = "fit.h5";
  files.hdf5_attributes = InputAttributes(record);
  files.hdf5_tables = std::move(tables);
  return files;
}

ResultFiles ValidationResultFiles(const PreparedCalibration& run, const std::vector<double>& holdout_mass_g,
                                  const HoldoutValidation& validation) {
  json record = InputsRecord(run, "validate");
  record["holdout_mass_g"] = holdout_mass_g;
  record["rms_error_uC_per_kg"] = validation.rms_error_uC_per_kg;
  using R = HeldOutReading;
  const auto& held = validation.readings;
  ResultTable rows{"validation", {}}, summary{"validation_summary", {}};
  rows.Number("line", "1", Numbers(held, [](const R& r) { return r.line; }))
      .Number("rh_percent", "%", Numbers(held, [](const R& r) { return r.rh_percent; }))
      .Number("mass_loading_g", "g", Numbers(held, [](const R& r) { return r.mass_loading_g; }))
      .Number("time_s", "s", Numbers(held, [](const R& r) { return r.time_s; }))
      .Number("measured_uC_per_kg", "uC/kg", Numbers(held, [](const R& r) { return r.measured_uC_per_kg; }))
      .Number("predicted_uC_per_kg", "uC/kg", Numbers(held, [](const R& r) { return r.predicted_uC_per_kg; }))
      .Number("sigma_uC_per_kg", "uC/kg", Numbers(held, [](const R& r) { return r.sigma_uC_per_kg; }))
      .Number("error_uC_per_kg", "uC/kg", Numbers(held, [](const R& r) { return r.error_uC_per_kg; }))
      .Number("normalized_error", "1", Numbers(held, [](const R& r) { return r.normalized_error; }));
  using C = HeldOutCondition;
  const auto& per = validation.conditions;
  summary.Number("rh_percent", "%", Numbers(per, [](const C& c) { return c.rh_percent; }))
      .Number("mass_loading_g", "g", Numbers(per, [](const C& c) { return c.mass_loading_g; }))
      .Number("num_points", "1", Numbers(per, [](const C& c) { return c.num_points; }))
      .Number("fit_points", "1", Numbers(per, [](const C& c) { return c.fit_points; }))
      .Number("fitted_work_function_difference_eV", "eV",
              Numbers(per, [](const C& c) { return c.work_function_difference_eV; }))
      .Number("standard_error_eV", "eV", Numbers(per, [](const C& c) { return c.standard_error_eV; }))
      .Number("rms_error_uC_per_kg", "uC/kg", Numbers(per, [](const C& c) { return c.rms_error_uC_per_kg; }))
      .Number("rms_normalized_error", "1", Numbers(per, [](const C& c) { return c.rms_normalized_error; }))
      .Number("max_abs_normalized_error", "1", Numbers(per, [](const C& c) { return c.max_abs_normalized_error; }));
  record["conditions"] = TableRecords(summary);
  ResultFiles files;
  files.texts = {{"validation.csv", rows.FormatCsv()},
                 {"validation_summary.csv", summary.FormatCsv()},
                 {"validation.json", detail::JsonText(record)}};
  files.hdf5_name = "validation.h5";
  files.hdf5_attributes = InputAttributes(record);
  files.hdf5_tables = {rows, summary, ResponsesTable(run.forward.responses)};
  return files;
}

ResultFiles DiagnosisResultFiles(const PreparedCalibration& run, const DiagnosisReport& r,
                                 const std::optional<DemCorrection>& correction) {
  json record = InputsRecord(run, "diagnose");
  record["verdict"] = VerdictName(r.verdict);
  record["headline"] = r.headline;
  record["chosen"] = r.chosen >= 0 ? json(r.candidates[static_cast<std::size_t>(r.chosen)].name) : json();
  json equally = json::array();
  for (const int k : r.equally_good) equally.push_back(r.candidates[static_cast<std::size_t>(k)].name);
  record["equally_good"] = equally;
  record["distinguishing_measurement"] = r.distinguishing_measurement;
  record["location"] = r.location;
  record["reasoning"] = r.reasoning;
  json uncertainties = {{"sigma_scale_free", !r.sigma_trusted},
                        {"birge_ratio", r.sigma_scale.birge_ratio},
                        {"birge_ratio_95_interval", {r.sigma_scale.lower, r.sigma_scale.upper}},
                        {"note", r.sigma_note},
                        {"baseline_residuals_structured", r.baseline_structured},
                        {"realizations", r.weights.realizations},
                        {"packing_warning", r.packing_warning}};
  if (r.weights.pooled)
    uncertainties["pooled_variance"] = {{"relative", r.weights.pooled->relative},
                                        {"floor_uC_per_kg", r.weights.pooled->floor_uC_per_kg},
                                        {"dof", r.weights.pooled->dof}};
  record["uncertainties"] = uncertainties;
  auto readings_json = [](const std::vector<BadReadingEntry>& list) {
    json out = json::array();
    for (const BadReadingEntry& b : list)
      out.push_back({{"line", b.line}, {"rh_percent", b.rh_percent}, {"mass_loading_g", b.mass_loading_g},
                     {"time_s", b.time_s}, {"q_per_m_uC_per_kg", b.q_per_m_uC_per_kg},
                     {"predicted_uC_per_kg", b.predicted_uC_per_kg}, {"z", b.z}});
    return out;
  };
  record["bad_readings_set_aside"] = readings_json(r.bad_readings);
  record["bad_readings_kept"] = readings_json(r.bad_readings_kept);
  record["bad_readings_note"] = r.bad_readings_note;
  record["headline_with_every_reading"] = r.with_every_reading;
  record["baseline"] = CandidateRecord(r.baseline, r.baseline.aicc);
  json candidates = json::array();
  for (const auto& c : r.candidates) candidates.push_back(CandidateRecord(c, r.baseline.aicc));
  record["candidates"] = candidates;
  json undetectable = json::array();
  for (std::size_t k = 0; k < r.undetectable.size(); ++k)
    undetectable.push_back({{"mechanism", r.undetectable[k]}, {"why", r.undetectable_reason[k]}});
  record["could_not_reveal"] = undetectable;
  json masked = json::array();
  for (std::size_t k = 0; k < r.masked.size(); ++k) masked.push_back({{"mechanism", r.masked[k]}, {"why", r.masked_reason[k]}});
  record["could_hide_under_chosen"] = masked;
  record["scores"] =
      "AICc = chi^2 + 2k + 2k(k+1)/(n-k-1), BIC = chi^2 + k ln n, k the fitted quantities not on a bound; the "
      "likelihood-ratio p-value of chi^2(baseline) - chi^2(candidate) with the difference in k degrees of freedom; "
      "the F-test p-value of the same difference over the candidate's chi^2 per degree of freedom (free of the "
      "sigma's common scale); "
      "the held-out error: RMS of (prediction - reading)/sigma over each mass loading predicted by a fit without it";

  std::vector<ResultTable> tables = {CandidatesTable(r), ParametersTable(r), ReadingsTable(run.inputs.table, r),
                                     ResidualMapTable(r), StructureTable(r)};
  std::vector<std::string> lines = r.lines;
  // What the coupled DEM said of the verdict's model, next to the headline.
  if (correction) {
    record["fidelity_flagged"] = correction->after.flagged;
    if (std::isfinite(correction->expected_rms_sigma))
      record["fidelity_expected_rms_sigma"] = correction->expected_rms_sigma;
  }
  const auto after_headline = lines.size() > 3 ? lines.begin() + 3 : lines.end();
  if (correction && correction->after.flagged) {
    lines.insert(after_headline, correction->flag);
  } else if (!correction && r.chosen >= 0) {
    lines.insert(after_headline,
                 "Not checked against the coupled DEM (--no-fidelity): the parameters are the reduced model's, which "
                 "may sit standard errors off the coupled DEM's where its predictions are within a fraction of sigma "
                 "(on data/concealed/c03.csv tau_w at 90 % came out 44.8 +- 8.8 s against the truth, 25 s; "
                 "docs/validation.md); the default check corrects them.");
  }
  ResultFiles files;
  if (correction) {
    const std::string what = "(reduced model - coupled DEM at the chosen model's fitted parameters) / sigma at every reading";
    for (const auto& [name, check] : {std::pair<std::string, const FidelityCheck*>{"fidelity", &correction->before},
                                      {"fidelity_after_correction", &correction->after}}) {
      json one = FidelityRecord(*check, check->readings.empty() ? -1.0 : check->rms_sigma, what);
      one["candidate"] = name == "fidelity" ? correction->candidate : correction->corrected.name;
      record[name] = one;
      tables.push_back(FidelityTable(*check, name, "reduced_model_uC_per_kg"));
    }
    json rounds = json::array();
    for (const CorrectionRound& c : correction->rounds)
      rounds.push_back({{"round", c.round},
                        {"rms_sigma", c.rms_sigma},
                        {"reduced_chi2", c.reduced_chi2},
                        {"largest_move_in_standard_errors", NumberOrNull(c.largest_move_standard_errors)}});
    record["correction_rounds"] = rounds;
    record["corrected"] = CandidateRecord(correction->corrected, r.baseline.aicc);
    files.texts.emplace_back("fidelity.csv", tables[5].FormatCsv());
    lines.insert(lines.end(), correction->lines.begin(), correction->lines.end());
  }
  std::string text;
  for (const auto& l : lines) text += l + "\n";
  files.texts.emplace_back("diagnosis.txt", text);
  files.texts.emplace_back("candidates.csv", tables[0].FormatCsv());
  files.texts.emplace_back("readings.csv", tables[2].FormatCsv());
  files.texts.emplace_back("diagnosis.json", detail::JsonText(record));
  files.hdf5_name = "diagnosis.h5";
  files.hdf5_attributes = InputAttributes(record);
  files.hdf5_tables = std::move(tables);
  return files;
}

StoredFit ReadFitResults(const ResultsFile& file, const std::string& path) {
  const ResultTable& fits = NeedTable(file, "work_function_fit", path);
  StoredFit out;
  out.rh_percent = NeedColumn(fits, "rh_percent", path).numbers;
  out.work_function_difference_eV = NeedColumn(fits, "work_function_difference_eV", path).numbers;
  out.standard_error_eV = NeedColumn(fits, "standard_error_eV", path).numbers;
  for (const double c : NeedColumn(fits, "converged", path).numbers) out.converged.push_back(c == 1.0);
  out.table = Attribute(file, "table");
  out.config = Attribute(file, "config");
  out.selected_curve = Attribute(file, "selected_curve");
  out.selected_curve_reason = Attribute(file, "selected_curve_reason");
  return out;
}

std::string FitCurveForms(const ResultsFile& file, const std::string& path) {
  std::string list;
  for (const auto& f : NeedColumn(NeedTable(file, "humidity_curves", path), "form", path).texts)
    list += (list.empty() ? "" : ", ") + f;
  return list;
}

StoredCurve ReadFitCurve(const ResultsFile& file, const std::string& path, const std::string& form_name) {
  const ResultTable& curves = NeedTable(file, "humidity_curves", path);
  const ResultTable& params = NeedTable(file, "curve_parameters", path);
  const ResultTable& cov = NeedTable(file, "curve_covariance", path);
  StoredCurve c;
  if (!CurveFormOf(form_name, c.form))
    throw ConfigError("--form " + form_name + ": no such curve form; " + path + " has " + FitCurveForms(file, path));
  const auto& forms = NeedColumn(curves, "form", path).texts;
  const auto row = std::find(forms.begin(), forms.end(), form_name);
  if (row == forms.end())
    throw ConfigError("--form " + form_name + ": " + path + " has no " + form_name + " curve; it has " +
                      FitCurveForms(file, path));
  const auto r = static_cast<std::size_t>(row - forms.begin());
  auto at = [&](const char* column) {
    const ResultColumn* col = curves.Column(column);
    return col && r < col->numbers.size() ? col->numbers[r] : kNan;
  };
  c.chi2 = at("chi2");
  c.reduced_chi2 = at("reduced_chi2");
  c.p_value = at("p_value");
  c.aicc = at("aicc");
  const auto& pf = NeedColumn(params, "form", path).texts;
  const auto& pn = NeedColumn(params, "parameter", path).texts;
  const auto& pv = NeedColumn(params, "value", path).numbers;
  for (std::size_t i = 0; i < pf.size() && i < pn.size() && i < pv.size(); ++i)
    if (pf[i] == form_name) {
      c.names.push_back(pn[i]);
      c.parameters.push_back(pv[i]);
    }
  const auto& cf = NeedColumn(cov, "form", path).texts;
  const auto& cv = NeedColumn(cov, "covariance", path).numbers;
  for (std::size_t i = 0; i < cf.size() && i < cv.size(); ++i)
    if (cf[i] == form_name) c.covariance.push_back(cv[i]);
  const std::size_t k = c.parameters.size();
  if (k == 0 || std::isnan(EvaluateCurve(c.form, c.parameters, 50.0)))
    throw InputError(path + ": the " + form_name + " curve's parameters are missing or incomplete");
  if (c.covariance.size() != k * k) c.covariance.assign(k * k, kNan);
  return c;
}

}  // namespace tribo::calibration
