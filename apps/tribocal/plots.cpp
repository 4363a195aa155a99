// The gnuplot scripts of the calibration commands' plots (plots.hpp).
#include "plots.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>

#include "tribo/calibration/text.hpp"

namespace tribo::app {
namespace fs = std::filesystem;
using namespace calibration;

namespace {

std::string Text(double v) { return RoundTripText(v); }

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

void PlotFit(const fs::path& dir, const std::vector<CurveFit>& curves, const std::optional<CurveChoice>& choice,
             double rh_lo, double rh_hi, const fs::path& png) {
  const fs::path script = dir / "fit.gnuplot";
  {
    std::ofstream g(script);
    // The chosen curve's 1- and 2-sigma bands (the delta method), over the fitted range.
    const bool band = choice && std::isfinite(CurveSigma(choice->curve.form, choice->curve.parameters,
                                                                      choice->curve.covariance, 0.5 * (rh_lo + rh_hi)));
    if (band) {
      // Comma-separated with a header line, as the script reads every data
      // file (datafile separator ',', columnheaders): else gnuplot skips it.
      g << "$band << EOD\nrh_percent,lower_2sigma_eV,upper_2sigma_eV,lower_1sigma_eV,upper_1sigma_eV\n";
      for (int k = 0; k <= 200; ++k) {
        const double x = rh_lo + (rh_hi - rh_lo) * k / 200.0;
        const double v = choice->curve.Evaluate(x);
        const double s = CurveSigma(choice->curve.form, choice->curve.parameters, choice->curve.covariance, x);
        g << Text(x) << "," << Text(v - 2 * s) << "," << Text(v + 2 * s) << "," << Text(v - s) << "," << Text(v + s)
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
      // The legend says which curve is used and why, and which has the best
      // AICc when that is another (it may fail its test, or lose on parameters).
      std::string tags;
      if (best) tags = curves[k].passes() ? "best AICc" : "best AICc, fails its fit test";
      if (chosen)
        tags += std::string(tags.empty() ? "" : "; ") + (choice->no_form_passes ? "used: no form passes" : "chosen");
      g << ", '" << (dir / "delta_phi_curve.csv").string() << "' using 1:" << k + 2 << " with lines lw "
        << (chosen ? 2.5 : 1.0) << " title '" << CurveFormName(curves[k].form) << (tags.empty() ? "" : " (" + tags + ")")
        << "'";
    }
    g << "\nunset xrange\nset autoscale\nset offsets 0, 0, 0, 0\n"
      << "set xlabel 'measured q/m [uC/kg]'\nset ylabel 'predicted q/m [uC/kg]'\nset key outside right top\n"
      << "plot '" << (dir / "residuals.csv").string()
      << "' using 'measured_uC_per_kg':'predicted_uC_per_kg' with points pt 7 title 'readings', x with lines dt 2 title 'predicted = measured'\n"
      << "unset multiplot\n";
  }
  RunGnuplot(script, png, "fit.png");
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

void PlotValidation(const fs::path& png) {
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

void PlotResidualMap(const fs::path& dir, const DiagnosisReport& r, const ExperimentTable& table,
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

void PlotReadings(const fs::path& dir, const DiagnosisReport& r, const ExperimentTable& table,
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
  std::vector<const FittedParameter*> per_rh;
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

}  // namespace tribo::app
