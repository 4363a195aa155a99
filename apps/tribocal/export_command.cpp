#include "export_command.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "fit_runs.hpp"
#include "tribo/calibration/humidity_curve_fit.hpp"
#include "tribo/calibration/result_tables.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::app {
namespace {

namespace fs = std::filesystem;
using calibration::CurveForm;
using calibration::ResultColumn;
using calibration::ResultTable;
using calibration::ResultsFile;

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

std::string Text(double v) { return calibration::RoundTripText(v); }

// A curve of the fit as its results file holds it.
struct StoredCurve {
  CurveForm form = CurveForm::kLinear;
  std::vector<std::string> names;
  std::vector<double> parameters, covariance;
  double chi2 = kNan, reduced_chi2 = kNan, p_value = kNan, aicc = kNan;
};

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

std::string FormsIn(const ResultTable& curves, const std::string& path) {
  std::string list;
  for (const auto& f : NeedColumn(curves, "form", path).texts) list += (list.empty() ? "" : ", ") + f;
  return list;
}

StoredCurve ReadCurve(const ResultsFile& file, const std::string& path, const std::string& form_name) {
  const ResultTable& curves = NeedTable(file, "humidity_curves", path);
  const ResultTable& params = NeedTable(file, "curve_parameters", path);
  const ResultTable& cov = NeedTable(file, "curve_covariance", path);
  StoredCurve c;
  if (!calibration::CurveFormOf(form_name, c.form))
    throw ConfigError("--form " + form_name + ": no such curve form; " + path + " has " + FormsIn(curves, path));
  const auto& forms = NeedColumn(curves, "form", path).texts;
  const auto row = std::find(forms.begin(), forms.end(), form_name);
  if (row == forms.end())
    throw ConfigError("--form " + form_name + ": " + path + " has no " + form_name + " curve; it has " +
                      FormsIn(curves, path));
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
  if (k == 0 || std::isnan(calibration::EvaluateCurve(c.form, c.parameters, 50.0)))
    throw InputError(path + ": the " + form_name + " curve's parameters are missing or incomplete");
  if (c.covariance.size() != k * k) c.covariance.assign(k * k, kNan);
  return c;
}

// "LO:HI:STEP" or "a,b,c", in %, strictly increasing within [0, 100].
std::vector<double> ParseGrid(const std::string& spec) {
  const std::string what = "--rh '" + spec + "': ";
  auto number = [&](const std::string& s) {
    std::size_t used = 0;
    double v = kNan;
    try {
      v = std::stod(s, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != s.size() || !std::isfinite(v))
      throw ConfigError(what + "'" + s + "' is not a number; give LO:HI:STEP (e.g. 0:100:1) or a comma-separated "
                        "list of humidities in %");
    return v;
  };
  std::vector<double> grid;
  if (spec.find(':') != std::string::npos) {
    std::vector<std::string> parts;
    std::stringstream in(spec);
    for (std::string p; std::getline(in, p, ':');) parts.push_back(p);
    if (parts.size() != 3) throw ConfigError(what + "expected LO:HI:STEP, e.g. 0:100:1");
    const double lo = number(parts[0]), hi = number(parts[1]), step = number(parts[2]);
    if (!(step > 0.0)) throw ConfigError(what + "STEP must be > 0; got " + Text(step));
    if (!(hi >= lo)) throw ConfigError(what + "HI must be >= LO; got " + Text(lo) + " and " + Text(hi));
    const double count = std::floor((hi - lo) / step + 1e-9) + 1.0;
    if (count > 100001.0) throw ConfigError(what + "at most 100001 points; this grid has " + Text(count));
    for (int k = 0; k < static_cast<int>(count); ++k) grid.push_back(lo + k * step);
  } else {
    std::stringstream in(spec);
    for (std::string p; std::getline(in, p, ',');) grid.push_back(number(p));
  }
  if (grid.empty()) throw ConfigError(what + "no humidity in it");
  for (std::size_t k = 0; k < grid.size(); ++k) {
    if (grid[k] < 0.0 || grid[k] > 100.0)
      throw ConfigError(what + "relative humidities lie in [0, 100] %; got " + Text(grid[k]));
    if (k > 0 && !(grid[k] > grid[k - 1]))
      throw ConfigError(what + "humidities must increase strictly; " + Text(grid[k]) + " follows " + Text(grid[k - 1]));
  }
  return grid;
}

std::string Attribute(const ResultsFile& file, const std::string& name) {
  const std::string* v = file.Attribute("tribocal." + name);
  return v ? *v : std::string();
}

std::string FormatOf(const ExportRequest& request) {
  if (!request.format.empty()) {
    if (request.format != "csv" && request.format != "json" && request.format != "toml")
      throw ConfigError("--format " + request.format + ": allowed are csv, json, toml");
    return request.format;
  }
  const std::string ext = fs::path(request.output_path).extension().string();
  if (ext == ".json") return "json";
  if (ext == ".toml") return "toml";
  return "csv";
}

}  // namespace

ExportReport RunExport(const ExportRequest& request) {
  fs::path path = request.fit_path;
  if (fs::is_directory(path)) path /= "fit.h5";
  if (!fs::is_regular_file(path))
    throw InputError(path.string() + ": no such file (give a `tribocal fit` output folder or its fit.h5)");
  const std::string where = path.string();
  const std::string format = FormatOf(request);
  const ResultsFile file = calibration::ReadResultsHdf5(where);

  // The per-humidity fits and the range they cover.
  const ResultTable& fits = NeedTable(file, "work_function_fit", where);
  const auto& rh = NeedColumn(fits, "rh_percent", where).numbers;
  const auto& phi = NeedColumn(fits, "work_function_difference_eV", where).numbers;
  const auto& se = NeedColumn(fits, "standard_error_eV", where).numbers;
  const auto& converged = NeedColumn(fits, "converged", where).numbers;
  double lo = kNan, hi = kNan;
  for (std::size_t i = 0; i < rh.size() && i < converged.size(); ++i)
    if (converged[i] == 1.0) {
      lo = std::isnan(lo) ? rh[i] : std::min(lo, rh[i]);
      hi = std::isnan(hi) ? rh[i] : std::max(hi, rh[i]);
    }
  if (std::isnan(lo)) throw InputError(where + ": no converged per-humidity fit");

  // The curve: named, or the one the fit selected.
  std::string form_name = request.form.value_or(Attribute(file, "selected_curve"));
  if (form_name.empty() || form_name == "null")
    throw ConfigError(where + ": the fit selected no curve (" +
                      (Attribute(file, "selected_curve_reason").empty() ? std::string("too few humidities for an AICc")
                                                                        : Attribute(file, "selected_curve_reason")) +
                      "); name one with --form (" + FormsIn(NeedTable(file, "humidity_curves", where), where) + ")");
  const StoredCurve curve = ReadCurve(file, where, form_name);

  std::vector<double> grid =
      request.rh_grid.empty() ? ParseGrid(Text(lo) + ":" + Text(hi) + ":1") : ParseGrid(request.rh_grid);
  if (request.rh_grid.empty() && grid.back() < hi - 1e-9) grid.push_back(hi);  // the range's end, off the 1 % steps
  auto beyond = [&](double x) { return x < lo - 1e-9 || x > hi + 1e-9; };  // outside the fitted range
  const auto outside = static_cast<std::size_t>(std::count_if(grid.begin(), grid.end(), beyond));
  if (outside > 0 && !request.extrapolate)
    throw ConfigError("--rh: " + std::to_string(outside) + " of the " + std::to_string(grid.size()) +
                      " humidities lie outside the fitted range " + Text(lo) + "-" + Text(hi) + " % of " + where +
                      "; give --extrapolate to export them anyway");
  struct Row {
    double rh, phi, sigma;
    bool outside;
  };
  std::vector<Row> rows;
  for (const double x : grid)
    rows.push_back({x, calibration::EvaluateCurve(curve.form, curve.parameters, x),
                    calibration::CurveSigma(curve.form, curve.parameters, curve.covariance, x), beyond(x)});
  const bool band = std::all_of(rows.begin(), rows.end(), [](const Row& r) { return std::isfinite(r.sigma); });

  const std::string table = Attribute(file, "table"), config = Attribute(file, "config");
  std::string params;
  for (std::size_t j = 0; j < curve.names.size(); ++j)
    params += (j ? ", " : "") + curve.names[j] + " = " + Text(curve.parameters[j]);
  // The goodness of fit, where it is defined (the monotone curve through
  // monotone values has no degree of freedom left, and no AICc).
  std::string fit_text = std::isfinite(curve.p_value) ? "chi^2/dof " + Text(curve.reduced_chi2) + ", p = " +
                                                            Text(curve.p_value) + " against the per-humidity standard errors"
                                                      : "chi^2 " + Text(curve.chi2) + ", no degree of freedom left";
  fit_text += std::isfinite(curve.aicc) ? "; AICc " + Text(curve.aicc) : "; no AICc";
  const std::string band_text =
      band ? "sigma from the parameters' covariance by the delta method, sqrt(g' C g) with g the curve's gradient "
             "over its parameters; bands at 1 and 2 sigma"
           : "no band: the fit's covariance of this curve is singular or a parameter ended on its bound";
  const std::string range_text =
      "fitted range " + Text(lo) + "-" + Text(hi) + " % RH" +
      (outside > 0 ? "; " + std::to_string(outside) + " grid humidities lie outside it (extrapolated, --extrapolate)"
                   : "");

  std::ostringstream out;
  if (format == "json") {
    nlohmann::json j;
    j["source"] = where;
    j["table"] = table;
    j["config"] = config;
    j["form"] = form_name;
    nlohmann::json p = nlohmann::json::object();
    for (std::size_t k = 0; k < curve.names.size(); ++k) p[curve.names[k]] = curve.parameters[k];
    j["parameters"] = p;
    nlohmann::json cov = nlohmann::json::array();
    const std::size_t k = curve.parameters.size();
    for (std::size_t a = 0; a < k; ++a) {
      nlohmann::json row = nlohmann::json::array();
      for (std::size_t b = 0; b < k; ++b) {
        const double v = curve.covariance[a * k + b];
        row.push_back(std::isfinite(v) ? nlohmann::json(v) : nlohmann::json());
      }
      cov.push_back(row);
    }
    j["covariance"] = cov;
    auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); };
    j["goodness_of_fit"] = {{"chi2", num(curve.chi2)}, {"reduced_chi2", num(curve.reduced_chi2)},
                            {"p_value", num(curve.p_value)}, {"aicc", num(curve.aicc)}};
    j["band"] = band_text;
    j["fitted_range_percent"] = {lo, hi};
    j["extrapolated"] = outside > 0;
    nlohmann::json g = nlohmann::json::array();
    for (const Row& r : rows)
      g.push_back({{"rh_percent", r.rh},
                   {"delta_phi_eV", r.phi},
                   {"sigma_eV", num(r.sigma)},
                   {"lower_1sigma_eV", num(r.phi - r.sigma)},
                   {"upper_1sigma_eV", num(r.phi + r.sigma)},
                   {"lower_2sigma_eV", num(r.phi - 2.0 * r.sigma)},
                   {"upper_2sigma_eV", num(r.phi + 2.0 * r.sigma)},
                   {"extrapolated", r.outside}});
    j["grid"] = g;
    nlohmann::json ph = nlohmann::json::array();
    for (std::size_t i = 0; i < rh.size(); ++i)
      ph.push_back({{"rh_percent", rh[i]}, {"delta_phi_eV", num(phi[i])}, {"standard_error_eV", num(se[i])},
                    {"converged", converged[i] == 1.0}});
    j["per_humidity"] = ph;
    out << JsonText(j);
  } else {
    const char* c = "# ";
    out << c << "tribocal export: Delta phi(RH), the " << form_name << " curve of " << where << "\n"
        << c << "table " << table << "; bed " << config << "\n"
        << c << "curve: " << params << " (" << fit_text << ")\n"
        << c << "band: " << band_text << "\n"
        << c << range_text << "\n"
        << c << "per humidity (rh_percent, delta_phi_eV, standard_error_eV):";
    for (std::size_t i = 0; i < rh.size(); ++i)
      if (converged[i] == 1.0) out << (i ? "; " : " ") << Text(rh[i]) << ", " << Text(phi[i]) << ", " << Text(se[i]);
    out << "\n";
    if (format == "csv") {
      out << "rh_percent,delta_phi_eV,sigma_eV,lower_1sigma_eV,upper_1sigma_eV,lower_2sigma_eV,upper_2sigma_eV,"
             "extrapolated\n";
      auto cell = [](double v) { return std::isfinite(v) ? Text(v) : std::string(); };
      for (const Row& r : rows)
        out << Text(r.rh) << "," << Text(r.phi) << "," << cell(r.sigma) << "," << cell(r.phi - r.sigma) << ","
            << cell(r.phi + r.sigma) << "," << cell(r.phi - 2.0 * r.sigma) << "," << cell(r.phi + 2.0 * r.sigma)
            << "," << (r.outside ? 1 : 0) << "\n";
    } else {  // toml: what `tribocal simulate` reads
      out << c << "sigma_eV at each rh_percent below:";
      for (std::size_t i = 0; i < rows.size(); ++i) out << (i ? ", " : " ") << Text(rows[i].sigma);
      out << "\n" << c << "Paste into a `tribocal simulate` config (with charging.relative_humidity_percent).\n"
          << "[charging.humidity_curve]\nrh_percent = [";
      for (std::size_t i = 0; i < rows.size(); ++i) out << (i ? ", " : "") << Text(rows[i].rh);
      out << "]\nwork_function_difference_eV = [";
      for (std::size_t i = 0; i < rows.size(); ++i) out << (i ? ", " : "") << Text(rows[i].phi);
      out << "]\n";
    }
  }

  ExportReport report;
  report.form = form_name;
  report.points = rows.size();
  report.extrapolated = outside > 0;
  report.text = out.str();
  if (request.output_path.empty()) {
    std::cout << report.text;
    return report;
  }
  // Whole or not at all: a temporary beside the output, renamed over it.
  const fs::path target = request.output_path;
  const fs::path tmp = target.parent_path() / ("." + target.filename().string() + ".tmp");
  try {
    WriteText(tmp, report.text);
  } catch (const InputError&) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw InputError("-o " + target.string() + ": cannot write there");
  }
  std::error_code ec;
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw InputError("-o " + target.string() + ": cannot write there (" + ec.message() + ")");
  }
  return report;
}

}  // namespace tribo::app
