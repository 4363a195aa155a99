// A fitted Delta phi(RH) curve on a humidity grid with its bands
// (curve_export.hpp), read from a fit's results file through result_schema.
#include "tribo/calibration/curve_export.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "json_text.hpp"
#include "tribo/calibration/humidity_curve_fit.hpp"
#include "tribo/calibration/result_schema.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

namespace fs = std::filesystem;

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

std::string Text(double v) { return RoundTripText(v); }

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

std::string FormatOf(const CurveExportOptions& request) {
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

CurveExport ExportCurve(const std::string& fit_path, const CurveExportOptions& request) {
  fs::path path = fit_path;
  if (fs::is_directory(path)) path /= "fit.h5";
  if (!fs::is_regular_file(path))
    throw InputError(path.string() + ": no such file (give a `tribocal fit` output folder or its fit.h5)");
  const std::string where = path.string();
  const std::string format = FormatOf(request);
  const ResultsFile file = ReadResultsHdf5(where);

  // The per-humidity fits and the range they cover.
  const StoredFit fit = ReadFitResults(file, where);
  const auto& rh = fit.rh_percent;
  const auto& phi = fit.work_function_difference_eV;
  const auto& se = fit.standard_error_eV;
  const auto& converged = fit.converged;
  double lo = kNan, hi = kNan;
  for (std::size_t i = 0; i < rh.size() && i < converged.size(); ++i)
    if (converged[i]) {
      lo = std::isnan(lo) ? rh[i] : std::min(lo, rh[i]);
      hi = std::isnan(hi) ? rh[i] : std::max(hi, rh[i]);
    }
  if (std::isnan(lo)) throw InputError(where + ": no converged per-humidity fit");

  // The curve: named, or the one the fit selected.
  std::string form_name = request.form.value_or(fit.selected_curve);
  if (form_name.empty() || form_name == "null")
    throw ConfigError(where + ": the fit selected no curve (" +
                      (fit.selected_curve_reason.empty() ? std::string("no form could be tested at these humidities")
                                                         : fit.selected_curve_reason) +
                      "); name one with --form (" + FitCurveForms(file, where) + ")");
  const StoredCurve curve = ReadFitCurve(file, where, form_name);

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
    rows.push_back({x, EvaluateCurve(curve.form, curve.parameters, x),
                    CurveSigma(curve.form, curve.parameters, curve.covariance, x), beyond(x)});
  const bool band = std::all_of(rows.begin(), rows.end(), [](const Row& r) { return std::isfinite(r.sigma); });

  const std::string& table = fit.table;
  const std::string& config = fit.config;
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
                    {"converged", static_cast<bool>(converged[i])}});
    j["per_humidity"] = ph;
    out << detail::JsonText(j);
  } else {
    const char* c = "# ";
    out << c << "tribocal export: Delta phi(RH), the " << form_name << " curve of " << where << "\n"
        << c << "table " << table << "; bed " << config << "\n"
        << c << "curve: " << params << " (" << fit_text << ")\n"
        << c << "band: " << band_text << "\n"
        << c << range_text << "\n"
        << c << "per humidity (rh_percent, delta_phi_eV, standard_error_eV):";
    for (std::size_t i = 0; i < rh.size(); ++i)
      if (converged[i]) out << (i ? "; " : " ") << Text(rh[i]) << ", " << Text(phi[i]) << ", " << Text(se[i]);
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

  CurveExport report;
  report.form = form_name;
  report.points = rows.size();
  report.extrapolated = outside > 0;
  report.text = out.str();
  return report;
}

}  // namespace tribo::calibration
