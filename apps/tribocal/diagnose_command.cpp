#include "diagnose_command.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "fit_runs.hpp"
#include "progress.hpp"
#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"
#include "tribo/calibration/response_cache.hpp"
#include "tribo/calibration/text.hpp"

namespace tribo::app {
namespace fs = std::filesystem;
using calibration::BedCondition;
using calibration::CandidateFit;
using calibration::DiagnosisReport;

namespace {

std::string Text(double v) { return calibration::RoundTripText(v); }

const std::vector<std::string> kDiagnoseOutputs = {"diagnosis.txt", "diagnosis.json", "diagnosis.h5",  "candidates.csv",
                                                   "readings.csv",  "fidelity.csv",   "residual_map.png", "q_per_m.png",
                                                   "ranking.png",   "parameters.png"};

nlohmann::json NumberOrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

nlohmann::json CandidateJson(const CandidateFit& c, double baseline_aicc) {
  nlohmann::json params = nlohmann::json::array();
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
                      {"range_2se_open", {p.range_open_lower, p.range_open_upper}}});
  nlohmann::json phi = nlohmann::json::array();
  for (std::size_t h = 0; h < c.rh_percent.size(); ++h)
    phi.push_back({{"rh_percent", c.rh_percent[h]},
                   {"delta_phi_eV", NumberOrNull(c.delta_phi_eV[h])},
                   {"standard_error_eV", NumberOrNull(c.delta_phi_se_eV[h])}});
  nlohmann::json cov = nlohmann::json::array();
  const std::size_t n = c.covariance_names.size();
  for (std::size_t i = 0; i < n; ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (std::size_t j = 0; j < n; ++j) row.push_back(NumberOrNull(c.covariance[i * n + j]));
    cov.push_back(row);
  }
  return {{"name", c.name},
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
          {"held_out_rms_sigma", NumberOrNull(c.held_out_rms_sigma)},
          {"errors_from_dem", c.errors_from_dem},
          {"delta_phi", phi},
          {"parameters", params},
          {"covariance_names", c.covariance_names},
          {"covariance", cov},
          {"covariance_units", "products of the quantities' units (eV, the parameter's unit, log10 for log-scale ones)"}};
}

calibration::ResultTable CandidatesTable(const DiagnosisReport& r) {
  std::vector<std::string> name;
  std::vector<double> chi2, n, k, red, p, aicc, daicc, bic, lrt, held;
  auto add = [&](const CandidateFit& c) {
    name.push_back(c.name);
    chi2.push_back(c.chi2);
    n.push_back(c.readings);
    k.push_back(c.fitted);
    red.push_back(c.reduced_chi2());
    p.push_back(c.p_value);
    aicc.push_back(c.aicc);
    daicc.push_back(c.aicc - r.baseline.aicc);
    bic.push_back(c.bic);
    lrt.push_back(c.lrt_p_value);
    held.push_back(c.held_out_rms_sigma);
  };
  add(r.baseline);
  for (const auto& c : r.candidates) add(c);
  calibration::ResultTable t{"candidates", {}};
  t.Text("candidate", name)
      .Number("chi2", "1", chi2)
      .Number("readings", "1", n)
      .Number("fitted_parameters", "1", k)
      .Number("reduced_chi2", "1", red)
      .Number("p_value", "1", p)
      .Number("aicc", "1", aicc)
      .Number("delta_aicc_to_baseline", "1", daicc)
      .Number("bic", "1", bic)
      .Number("lrt_p_value", "1", lrt)
      .Number("held_out_rms_sigma", "1", held);
  return t;
}

calibration::ResultTable ParametersTable(const DiagnosisReport& r) {
  std::vector<std::string> cand, mech, name;
  std::vector<double> rh, value, se, lse, lo, hi, bound, r2lo, r2hi;
  auto add = [&](const CandidateFit& c) {
    for (std::size_t h = 0; h < c.rh_percent.size(); ++h) {
      cand.push_back(c.name);
      mech.push_back("");
      name.push_back("delta_phi_eV");
      rh.push_back(c.rh_percent[h]);
      value.push_back(c.delta_phi_eV[h]);
      se.push_back(c.delta_phi_se_eV[h]);
      lse.push_back(std::numeric_limits<double>::quiet_NaN());
      lo.push_back(-20.0);
      hi.push_back(20.0);
      bound.push_back(0.0);
      r2lo.push_back(std::numeric_limits<double>::quiet_NaN());
      r2hi.push_back(std::numeric_limits<double>::quiet_NaN());
    }
    for (const auto& p : c.parameters) {
      cand.push_back(c.name);
      mech.push_back(p.mechanism);
      name.push_back(p.name);
      rh.push_back(p.rh_percent);
      value.push_back(p.value);
      se.push_back(p.standard_error);
      lse.push_back(p.log10_standard_error);
      lo.push_back(p.lower);
      hi.push_back(p.upper);
      bound.push_back(p.at_bound ? 1.0 : 0.0);
      r2lo.push_back(p.range_2se_lower);
      r2hi.push_back(p.range_2se_upper);
    }
  };
  add(r.baseline);
  for (const auto& c : r.candidates) add(c);
  calibration::ResultTable t{"parameters", {}};
  t.Text("candidate", cand)
      .Text("mechanism", mech)
      .Text("parameter", name)
      .Number("rh_percent", "%", rh)
      .Number("value", "the unit in the parameter's name", value)
      .Number("standard_error", "the unit in the parameter's name", se)
      .Number("log10_standard_error", "1", lse)
      .Number("lower", "the unit in the parameter's name", lo)
      .Number("upper", "the unit in the parameter's name", hi)
      .Number("at_bound", "1", bound)
      .Number("profile_2se_lower", "the unit in the parameter's name", r2lo)
      .Number("profile_2se_upper", "the unit in the parameter's name", r2hi);
  return t;
}

calibration::ResultTable ReadingsTable(const calibration::ExperimentTable& table, const DiagnosisReport& r) {
  std::vector<double> rh, mass, time, y, s, base, chosen;
  const CandidateFit* c = r.chosen >= 0 ? &r.candidates[static_cast<std::size_t>(r.chosen)]
                                        : (r.candidates.empty() ? nullptr : &r.candidates.front());
  for (std::size_t i = 0; i < table.rows.size(); ++i) {
    const auto& m = table.rows[i];
    rh.push_back(m.rh_percent);
    mass.push_back(m.mass_loading_g);
    time.push_back(m.time_s);
    y.push_back(m.q_per_m_uC_per_kg);
    s.push_back(m.sigma_uC_per_kg);
    base.push_back(r.baseline.predicted_uC_per_kg[i]);
    chosen.push_back(c ? c->predicted_uC_per_kg[i] : std::numeric_limits<double>::quiet_NaN());
  }
  calibration::ResultTable t{"readings", {}};
  t.Number("rh_percent", "%", rh)
      .Number("mass_loading_g", "g", mass)
      .Number("time_s", "s", time)
      .Number("measured_uC_per_kg", "uC/kg", y)
      .Number("sigma_uC_per_kg", "uC/kg", s)
      .Number("baseline_uC_per_kg", "uC/kg", base)
      .Number(r.chosen >= 0 ? "chosen_uC_per_kg" : "best_candidate_uC_per_kg", "uC/kg", chosen);
  return t;
}

calibration::ResultTable ResidualMapTable(const DiagnosisReport& r) {
  std::vector<double> rh, mass, n, ms, rel, z;
  std::vector<std::string> phase;
  for (const auto& c : r.residual_map) {
    rh.push_back(c.rh_percent);
    mass.push_back(c.mass_loading_g);
    phase.push_back(c.phase);
    n.push_back(c.readings);
    ms.push_back(c.mean_sigma);
    rel.push_back(c.mean_relative);
    z.push_back(c.z);
  }
  calibration::ResultTable t{"residual_map", {}};
  t.Number("rh_percent", "%", rh)
      .Number("mass_loading_g", "g", mass)
      .Text("phase", phase)
      .Number("readings", "1", n)
      .Number("mean_standardized_residual", "1", ms)
      .Number("mean_relative_magnitude_difference", "1", rel)
      .Number("z", "1", z);
  return t;
}

calibration::ResultTable StructureTable(const DiagnosisReport& r) {
  std::vector<std::string> name, meaning;
  std::vector<double> stat, p;
  for (const auto& s : r.structure) {
    name.push_back(s.name);
    stat.push_back(s.statistic);
    p.push_back(s.p_value);
    meaning.push_back(s.meaning);
  }
  calibration::ResultTable t{"structure_tests", {}};
  t.Text("test", name).Number("statistic", "1", stat).Number("p_value", "1", p).Text("meaning", meaning);
  return t;
}

// The largest change of a resolved mechanism parameter or Delta phi from
// one fit to the next, in the newer fit's standard errors (log10 ones for
// log-scale parameters); NaN when nothing is resolved in both.
double LargestMove(const CandidateFit& from, const CandidateFit& to) {
  double most = std::numeric_limits<double>::quiet_NaN();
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

// The coupled DEM at a fit's parameters for every bed condition of the
// humidities `at` (all when empty), each run kept in the cache: q/m at the
// table's readings there (NaN at the others).
std::vector<double> DemAtFit(const FitInputs& in, const DiagnoseRequest& request, const CandidateFit& c,
                             const calibration::ResponseCache& cache, const std::vector<std::size_t>& at = {}) {
  const auto& rows = in.table.rows;
  std::vector<double> dem(rows.size(), std::numeric_limits<double>::quiet_NaN());
  for (std::size_t h = 0; h < c.rh_percent.size(); ++h) {
    if (!at.empty() && std::find(at.begin(), at.end(), h) == at.end()) continue;
    const double rh = c.rh_percent[h];
    std::map<BedCondition, double> longest;
    for (const auto& m : rows)
      if (m.rh_percent == rh) longest[BedCondition::Of(m)] = std::max(longest[BedCondition::Of(m)], m.time_s);
    calibration::DemBed bed = in.bed;
    bed.mechanisms = c.SettingsAt(h);
    std::string values;
    for (const auto& m : c.values[h])
      for (const double v : m) values.append(" ").append(Text(v));
    for (const auto& [condition, until] : longest) {
      const std::string key = "tribocal diagnose fidelity run 1\nbuild " TRIBOCAL_BUILD_ID "\nthreads " +
                              std::to_string(bed.simulation.num_threads) + "\n" + condition.Describe() + "\nrh " +
                              Text(rh) + "\ndelta_phi_eV " + Text(c.delta_phi_eV[h]) + "\nmechanisms " + c.name +
                              values + "\nconfig:\n" + in.config_text;
      std::optional<calibration::ChargingResponse> run = cache.Load(key);
      if (!run || !run->Covers(until)) {
        ProgressBar bar("diagnose: coupled DEM, RH " + Text(rh) + " %, " + condition.Describe(), 1.0, request.progress);
        const calibration::ChargeSeries s = calibration::SimulateChargeSeries(
            bed, condition, c.delta_phi_eV[h], until, rh,
            [&](std::int64_t done, std::int64_t total) { bar.Update(static_cast<double>(done) / static_cast<double>(total)); });
        bar.Finish();
        run = calibration::ChargingResponse{s.time_s, s.q_per_m_uC_per_kg};
        cache.Store(key, *run);
      }
      for (std::size_t i = 0; i < rows.size(); ++i) {
        const auto& m = rows[i];
        if (m.rh_percent == rh && !(BedCondition::Of(m) < condition) && !(condition < BedCondition::Of(m)))
          dem[i] = run->At(m.time_s);
      }
    }
  }
  return dem;
}

// The coupled DEM at the chosen model's fitted parameters, for every
// humidity and bed condition of the table, against the reduced model.
calibration::ResultTable FidelityTable(const FitInputs& in, const DiagnoseRequest& request, const CandidateFit& c,
                                       const calibration::ResponseCache& cache, nlohmann::json& record,
                                       DiagnoseReport& report, const std::string& name, std::vector<double>& dem_per_row) {
  dem_per_row = DemAtFit(in, request, c, cache);
  std::vector<double> rh_col, mass_col, time_col, model_col, dem_col, sigma_col, diff_col;
  double sum2 = 0.0, worst = 0.0;
  const auto& rows = in.table.rows;
  for (std::size_t h = 0; h < c.rh_percent.size(); ++h) {
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const auto& m = rows[i];
      if (m.rh_percent != c.rh_percent[h]) continue;
      const double dem = dem_per_row[i], model = c.predicted_uC_per_kg[i];
      const double d = (model - dem) / m.sigma_uC_per_kg;
      sum2 += d * d;
      worst = std::max(worst, std::abs(d));
      rh_col.push_back(m.rh_percent);
      mass_col.push_back(m.mass_loading_g);
      time_col.push_back(m.time_s);
      model_col.push_back(model);
      dem_col.push_back(dem);
      sigma_col.push_back(m.sigma_uC_per_kg);
      diff_col.push_back(d);
    }
  }
  report.fidelity_rms_sigma = diff_col.empty() ? -1.0 : std::sqrt(sum2 / static_cast<double>(diff_col.size()));
  report.fidelity_flagged = report.fidelity_rms_sigma > 0.5;
  record[name] = {{"candidate", c.name},
                        {"rms_sigma", report.fidelity_rms_sigma},
                        {"max_abs_sigma", worst},
                        {"readings", diff_col.size()},
                        {"flagged", report.fidelity_flagged},
                        {"threshold_rms_sigma", 0.5},
                        {"what", "(reduced model - coupled DEM at the chosen model's fitted parameters) / sigma at every reading"}};
  calibration::ResultTable t{name, {}};
  t.Number("rh_percent", "%", rh_col)
      .Number("mass_loading_g", "g", mass_col)
      .Number("time_s", "s", time_col)
      .Number("reduced_model_uC_per_kg", "uC/kg", model_col)
      .Number("coupled_dem_uC_per_kg", "uC/kg", dem_col)
      .Number("sigma_uC_per_kg", "uC/kg", sigma_col)
      .Number("difference_sigma", "1", diff_col);
  return t;
}

// ----- Plots (gnuplot, data inline) ---------------------------------------------------

void PlotResidualMap(const fs::path& dir, const DiagnosisReport& r, const calibration::ExperimentTable& table,
                     const fs::path& png) {
  const auto rhs = table.RelativeHumidities(), masses = table.MassLoadings();
  const fs::path script = dir / "residual_map.gnuplot";
  {
    std::ofstream g(script);
    const char* phases[] = {"start", "rise", "plateau"};
    for (int p = 0; p < 3; ++p) {
      g << "$phase" << p << " << EOD\n";
      for (const auto& c : r.residual_map) {
        if (c.phase != phases[p]) continue;
        const auto mi = std::lower_bound(masses.begin(), masses.end(), c.mass_loading_g) - masses.begin();
        const auto hi = std::lower_bound(rhs.begin(), rhs.end(), c.rh_percent) - rhs.begin();
        g << mi << " " << hi << " " << c.mean_sigma << "\n";
      }
      g << "EOD\n";
    }
    g << "set terminal pngcairo size 1200,420 noenhanced\nset output '" << png.string() << "'\n"
      << "set multiplot layout 1,3 title 'tribocal diagnose: baseline residuals, mean (model - reading)/sigma per cell'\n"
      << "set palette defined (-4 'blue', 0 'white', 4 'red')\nset cbrange [-4:4]\nset xlabel 'mass loading [g]'\n"
      << "set ylabel 'RH [%]'\nset xtics (";
    for (std::size_t k = 0; k < masses.size(); ++k) g << (k ? ", " : "") << "'" << Text(masses[k]) << "' " << k;
    g << ")\nset ytics (";
    for (std::size_t k = 0; k < rhs.size(); ++k) g << (k ? ", " : "") << "'" << Text(rhs[k]) << "' " << k;
    g << ")\nset xrange [-0.5:" << masses.size() - 0.5 << "]\nset yrange [-0.5:" << rhs.size() - 0.5 << "]\n";
    for (int p = 0; p < 3; ++p)
      g << "set title '" << phases[p] << "'\nplot $phase" << p
        << " using 1:2:(0.5):(0.5):3 with boxxyerror fs solid 1.0 fc palette notitle, $phase" << p
        << " using 1:2:(sprintf('%.1f', $3)) with labels notitle\n";
    g << "unset multiplot\n";
  }
  RunGnuplot(script, png, "residual_map.png");
}

void PlotReadings(const fs::path& dir, const DiagnosisReport& r, const calibration::ExperimentTable& table,
                  const fs::path& png) {
  const auto rhs = table.RelativeHumidities(), masses = table.MassLoadings();
  const CandidateFit* c = r.chosen >= 0 ? &r.candidates[static_cast<std::size_t>(r.chosen)] : nullptr;
  const fs::path script = dir / "q_per_m.gnuplot";
  {
    std::ofstream g(script);
    for (std::size_t mi = 0; mi < masses.size(); ++mi)
      for (std::size_t hi = 0; hi < rhs.size(); ++hi) {
        g << "$d" << mi << "_" << hi << " << EOD\n";
        std::vector<std::size_t> idx;
        for (std::size_t i = 0; i < table.rows.size(); ++i)
          if (table.rows[i].mass_loading_g == masses[mi] && table.rows[i].rh_percent == rhs[hi]) idx.push_back(i);
        std::sort(idx.begin(), idx.end(), [&](auto a, auto b) { return table.rows[a].time_s < table.rows[b].time_s; });
        for (const std::size_t i : idx)
          g << table.rows[i].time_s << " " << table.rows[i].q_per_m_uC_per_kg << " " << table.rows[i].sigma_uC_per_kg
            << " " << r.baseline.predicted_uC_per_kg[i] << " " << (c ? c->predicted_uC_per_kg[i] : 0.0) << "\n";
        g << "EOD\n";
      }
    g << "set terminal pngcairo size 900," << 300 * masses.size() + 60 << " noenhanced\nset output '" << png.string()
      << "'\nset grid\nset key outside right\nset autoscale xfix\n"
      << "set offsets graph 0.02, graph 0.02, graph 0.05, graph 0.05\nset multiplot layout " << masses.size()
      << ",1 title 'tribocal diagnose: readings, baseline (dashed)" << (c ? " and " + c->name + " (solid)" : std::string())
      << "'\nset xlabel 'experiment time [s]'\nset ylabel 'q/m [uC/kg]'\n";
    for (std::size_t mi = 0; mi < masses.size(); ++mi) {
      g << "set title 'mass loading " << Text(masses[mi]) << " g'\nplot ";
      for (std::size_t hi = 0; hi < rhs.size(); ++hi) {
        const std::string d = "$d" + std::to_string(mi) + "_" + std::to_string(hi);
        g << (hi ? ", " : "") << d << " using 1:2:3 with yerrorbars pt 7 ps 0.6 lc " << hi + 1 << " title 'RH "
          << Text(rhs[hi]) << " %', " << d << " using 1:4 with lines dt 2 lc " << hi + 1 << " notitle";
        if (c) g << ", " << d << " using 1:5 with lines lw 1.5 lc " << hi + 1 << " notitle";
      }
      g << "\n";
    }
    g << "unset multiplot\n";
  }
  RunGnuplot(script, png, "q_per_m.png");
}

void PlotRanking(const fs::path& dir, const DiagnosisReport& r, const fs::path& png) {
  const fs::path script = dir / "ranking.gnuplot";
  {
    std::ofstream g(script);
    g << "$rank << EOD\n";
    for (std::size_t k = 0; k < r.candidates.size(); ++k)
      g << k << " " << r.candidates[k].aicc - r.baseline.aicc << " \"" << r.candidates[k].name << "\"\n";
    g << "EOD\nset terminal pngcairo size 900,500 noenhanced\nset output '" << png.string() << "'\n"
      << "set title 'tribocal diagnose: AICc of each candidate minus the baseline''s (lower is better)'\n"
      << "set style fill solid 0.6\nset boxwidth 0.7\nset grid ytics\nset xtics rotate by -40\n"
      << "set ylabel 'AICc - AICc(baseline)'\nplot $rank using 1:2:xtic(3) with boxes lc 3 notitle\n";
  }
  RunGnuplot(script, png, "ranking.png");
}

void PlotParameters(const fs::path& dir, const DiagnosisReport& r, const fs::path& png) {
  const CandidateFit* c = r.chosen >= 0 ? &r.candidates[static_cast<std::size_t>(r.chosen)] : nullptr;
  std::vector<const calibration::FittedParameter*> per_rh;
  if (c)
    for (const auto& p : c->parameters)
      if (std::isfinite(p.rh_percent)) per_rh.push_back(&p);
  const fs::path script = dir / "parameters.gnuplot";
  {
    std::ofstream g(script);
    g << "$phi << EOD\n";
    for (std::size_t h = 0; h < r.baseline.rh_percent.size(); ++h)
      g << r.baseline.rh_percent[h] << " " << r.baseline.delta_phi_eV[h] << " " << r.baseline.delta_phi_se_eV[h] << " "
        << (c ? c->delta_phi_eV[h] : 0.0) << " " << (c ? c->delta_phi_se_eV[h] : 0.0) << "\n";
    g << "EOD\n$par << EOD\n";
    // Error bars of one SE (in log10 for a log-scale parameter, so they stay positive).
    for (const auto* p : per_rh) {
      double lo = p->value, hi = p->value;
      if (p->log_scale && std::isfinite(p->log10_standard_error)) {
        lo = p->value / std::pow(10.0, p->log10_standard_error);
        hi = p->value * std::pow(10.0, p->log10_standard_error);
      } else if (std::isfinite(p->standard_error)) {
        lo = p->value - p->standard_error;
        hi = p->value + p->standard_error;
      }
      g << p->rh_percent << " " << p->value << " " << lo << " " << hi << "\n";
    }
    g << "EOD\nset terminal pngcairo size 900," << (per_rh.empty() ? 420 : 780) << " noenhanced\nset output '"
      << png.string() << "'\nset grid\nset key outside right top\nset offsets graph 0.05, graph 0.05, graph 0.05, graph 0.05\n"
      << "set multiplot layout " << (per_rh.empty() ? 1 : 2) << ",1\n"
      << "set xlabel 'relative humidity [%]'\nset ylabel 'Delta phi [eV]'\nset title 'Delta phi per humidity: baseline"
      << (c ? " and " + c->name : std::string()) << "'\nplot $phi using 1:2:3 with yerrorlines pt 7 title 'baseline'"
      << (c ? ", $phi using 1:4:5 with yerrorlines pt 5 title '" + c->name + "'" : std::string()) << "\n";
    if (!per_rh.empty()) {
      g << "set title '" << per_rh.front()->mechanism << "." << per_rh.front()->name << " per humidity'\nset ylabel '"
        << per_rh.front()->name << "'\n" << (per_rh.front()->log_scale ? "set logscale y\n" : "")
        << "plot $par using 1:2:3:4 with yerrorbars pt 7 title 'fitted +- 1 SE'\n";
    }
    g << "unset multiplot\n";
  }
  RunGnuplot(script, png, "parameters.png");
}

}  // namespace

DiagnoseReport RunDiagnose(const DiagnoseRequest& request) {
  // The bed must be the baseline: a config that switches mechanisms on
  // would hand the diagnosis its answer.
  {
    const dem::BedConfig config = dem::ReadBedConfig(request.config_path);
    if (!config.mechanisms.empty())
      throw ConfigError(config.Where("charging." + config.mechanisms.front().keyword) + ": diagnose takes the baseline bed; "
                        "[charging." + config.mechanisms.front().keyword +
                        "] switches a mechanism on (the diagnosis fits every mechanism itself): remove it");
  }
  calibration::CheckMechanismKeywords(request.mechanisms, "--mechanisms");  // before any run
  FitRequest fit;
  fit.table_path = request.table_path;
  fit.config_path = request.config_path;
  fit.sigma = request.sigma;
  fit.output_directory = request.output_directory;
  fit.cache_directory = request.cache_directory;
  fit.threads = request.threads;
  fit.progress = request.progress;
  fit.plot = request.plot;
  fit.forward_model = "reduced";
  std::optional<PreparedRun> prepared = Prepare(fit, "diagnose", kDiagnoseOutputs, nullptr);
  DiagnoseReport report;
  if (!prepared) {
    report.wrote_results = false;
    return report;
  }
  PreparedRun& run = *prepared;
  const auto& model = dynamic_cast<const calibration::ReducedChargingModel&>(*run.model);
  report.output_directory = request.output_directory;
  report.simulated = run.report.simulated;
  report.from_cache = run.report.from_cache;

  calibration::DiagnosisOptions options;
  options.pairs = request.pairs;
  options.mechanisms = request.mechanisms;
  options.threads = run.inputs.bed.simulation.num_threads;
  std::unique_ptr<ProgressBar> bar;
  options.progress = [&](int done, int total, const std::string& what) {
    if (!bar) bar = std::make_unique<ProgressBar>("diagnose: candidate fits", static_cast<double>(total), request.progress);
    bar->Update(static_cast<double>(done));
    (void)what;
  };
  const DiagnosisReport r = calibration::Diagnose(run.inputs.table, model, options);
  if (bar) bar->Finish();
  report.verdict = calibration::VerdictName(r.verdict);
  report.headline = r.headline;
  report.candidates = static_cast<int>(r.candidates.size());
  if (r.chosen >= 0) report.chosen = r.candidates[static_cast<std::size_t>(r.chosen)].name;

  nlohmann::json& record = run.record;
  record["verdict"] = report.verdict;
  record["headline"] = r.headline;
  record["chosen"] = r.chosen >= 0 ? nlohmann::json(report.chosen) : nlohmann::json();
  nlohmann::json equally = nlohmann::json::array();
  for (const int k : r.equally_good) equally.push_back(r.candidates[static_cast<std::size_t>(k)].name);
  record["equally_good"] = equally;
  record["distinguishing_measurement"] = r.distinguishing_measurement;
  record["location"] = r.location;
  record["reasoning"] = r.reasoning;
  record["baseline"] = CandidateJson(r.baseline, r.baseline.aicc);
  nlohmann::json cands = nlohmann::json::array();
  for (const auto& c : r.candidates) cands.push_back(CandidateJson(c, r.baseline.aicc));
  record["candidates"] = cands;
  nlohmann::json undetectable = nlohmann::json::array();
  for (std::size_t k = 0; k < r.undetectable.size(); ++k)
    undetectable.push_back({{"mechanism", r.undetectable[k]}, {"why", r.undetectable_reason[k]}});
  record["could_not_reveal"] = undetectable;
  record["scores"] =
      "AICc = chi^2 + 2k + 2k(k+1)/(n-k-1), BIC = chi^2 + k ln n, k the fitted quantities not on a bound; the "
      "likelihood-ratio p-value of chi^2(baseline) - chi^2(candidate) with the difference in k degrees of freedom; "
      "the held-out error: RMS of (prediction - reading)/sigma over each mass loading predicted by a fit without it";

  Staging& staging = *run.staging;
  std::vector<calibration::ResultTable> tables = {CandidatesTable(r), ParametersTable(r), ReadingsTable(run.inputs.table, r),
                                                  ResidualMapTable(r), StructureTable(r)};
  std::vector<std::string> lines = r.lines;
  if (request.fidelity && r.chosen >= 0) {
    // The coupled DEM at the chosen model's parameters; its difference from
    // the reduced model, held as a correction, refits the parameters (a
    // defect correction), and the DEM runs again at the corrected ones. The
    // difference depends on the parameters it was taken at, so it is taken
    // again at the newest parameters while the DEM still differs by more than
    // 0.5 sigma RMS or a parameter moved by more than half its standard error
    // in the last refit (at most kCorrectionRounds refits). The fixed point is
    // where the reduced model's gradient of chi^2 vanishes with the DEM's own
    // residuals: for readings the DEM makes exactly, the DEM's parameters.
    constexpr int kCorrectionRounds = 3;
    const std::string dir = request.cache_directory.value_or((fs::path(request.output_directory) / "responses").string());
    const calibration::ResponseCache cache(dir == "none" ? std::string() : dir);
    const CandidateFit& chosen = r.candidates[static_cast<std::size_t>(r.chosen)];
    std::vector<double> dem, dem_after;
    const calibration::ResultTable t = FidelityTable(run.inputs, request, chosen, cache, record, report, "fidelity", dem);
    const double before = report.fidelity_rms_sigma;
    std::vector<double> correction(dem.size());
    for (std::size_t i = 0; i < dem.size(); ++i) correction[i] = dem[i] - chosen.predicted_uC_per_kg[i];
    CandidateFit corrected = chosen;
    calibration::ResultTable t2{"fidelity_after_correction", {}};
    nlohmann::json rounds = nlohmann::json::array();
    for (int round = 1; round <= kCorrectionRounds; ++round) {
      CandidateFit next = calibration::RefitWithCorrection(run.inputs.table, model, corrected, r.baseline, correction, options);
      t2 = FidelityTable(run.inputs, request, next, cache, record, report, "fidelity_after_correction", dem_after);
      const double moved = LargestMove(corrected, next);
      rounds.push_back({{"round", round},
                        {"rms_sigma", report.fidelity_rms_sigma},
                        {"reduced_chi2", next.reduced_chi2()},
                        {"largest_move_in_standard_errors", NumberOrNull(moved)}});
      // The next correction: the DEM's difference from the reduced model
      // alone (the prediction less the correction it was fitted with).
      for (std::size_t i = 0; i < dem_after.size(); ++i)
        correction[i] = dem_after[i] - (next.predicted_uC_per_kg[i] - correction[i]);
      corrected = std::move(next);
      if (!report.fidelity_flagged && !(moved > 0.5)) break;
    }
    record["correction_rounds"] = rounds;
    // The corrected parameters' errors from the coupled DEM's own
    // sensitivities: each searched parameter moved by its standard error,
    // the DEM run at the humidities it acts on. (`correction` has moved on
    // to the DEM's difference at the corrected parameters; the one the last
    // refit used is rebuilt from its predictions.)
    {
      const FitInputs& inputs = run.inputs;
      std::vector<double> fitted_with(dem_after.size());
      for (std::size_t i = 0; i < fitted_with.size(); ++i)
        fitted_with[i] = corrected.predicted_uC_per_kg[i] - (dem_after[i] - correction[i]);
      std::vector<calibration::DemSensitivity> sensitivities;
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
        calibration::DemSensitivity d;
        d.parameter = k;
        d.step = step;
        d.at_fit_uC_per_kg = dem_after;
        d.shifted_uC_per_kg = dem_after;
        const std::vector<double> moved_dem = DemAtFit(inputs, request, shifted, cache, at);
        for (std::size_t i = 0; i < moved_dem.size(); ++i)
          if (!std::isnan(moved_dem[i])) d.shifted_uC_per_kg[i] = moved_dem[i];
        sensitivities.push_back(std::move(d));
      }
      calibration::ErrorsFromDemSensitivities(inputs.table, model, fitted_with, sensitivities, corrected, options);
    }
    record["corrected"] = CandidateJson(corrected, r.baseline.aicc);
    tables.push_back(t);
    tables.push_back(t2);
    WriteText(staging.File("fidelity.csv"), t.FormatCsv());
    auto rms = [](double v) { return Text(std::round(v * 1000.0) / 1000.0); };
    lines.push_back("");
    lines.push_back("Fidelity check: the coupled DEM at " + report.chosen +
                    "'s fitted parameters differs from the reduced model by " + rms(before) + " sigma RMS.");
    lines.push_back("Corrected by the coupled DEM (its difference held as a correction and the parameters refitted, " +
                    std::to_string(rounds.size()) + (rounds.size() == 1 ? " round" : " rounds") +
                    "; standard errors from the coupled DEM's sensitivities): " +
                    calibration::DescribeParameters(corrected) + "; Delta phi " + calibration::DescribeDeltaPhi(corrected) +
                    "; chi^2/dof " + rms(corrected.reduced_chi2()) + ", held-out error " +
                    rms(corrected.held_out_rms_sigma) + " sigma RMS.");
    lines.push_back("At the corrected parameters the coupled DEM and the corrected reduced model differ by " +
                    rms(report.fidelity_rms_sigma) + " sigma RMS" +
                    (report.fidelity_flagged ? " (above 0.5: the reduced model is not to be trusted here)" : " (below 0.5)") +
                    ".");
    if (report.fidelity_flagged)
      std::cerr << "tribocal: warning: the reduced model differs from the coupled DEM by " << report.fidelity_rms_sigma
                << " sigma RMS at the chosen model's corrected parameters (above 0.5): see diagnosis.h5\n";
  }
  std::string text;
  for (const auto& l : lines) text += l + "\n";
  WriteText(staging.File("diagnosis.txt"), text);
  WriteText(staging.File("candidates.csv"), tables[0].FormatCsv());
  WriteText(staging.File("readings.csv"), tables[2].FormatCsv());
  WriteText(staging.File("diagnosis.json"), JsonText(record));
  nlohmann::json inputs = record;  // the candidates are the tables
  for (const char* key : {"baseline", "candidates"}) inputs.erase(key);
  calibration::WriteResultsHdf5(staging.File("diagnosis.h5").string(), InputAttributes(inputs), tables);
  if (request.plot) {
    const fs::path dir = staging.File("residual_map.png").parent_path();
    PlotResidualMap(dir, r, run.inputs.table, staging.File("residual_map.png"));
    PlotReadings(dir, r, run.inputs.table, staging.File("q_per_m.png"));
    PlotRanking(dir, r, staging.File("ranking.png"));
    PlotParameters(dir, r, staging.File("parameters.png"));
  }
  staging.Commit();
  return report;
}

}  // namespace tribo::app
