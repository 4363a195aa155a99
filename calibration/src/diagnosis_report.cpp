// The diagnosis in words (detail/diagnosis_report.hpp): the location of the
// mismatch, the verdict's headline and reasoning, and diagnosis.txt.
#include "tribo/calibration/detail/diagnosis_report.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <utility>

#include "tribo/calibration/detail/diagnosis_weights.hpp"
#include "tribo/calibration/mechanics_candidates.hpp"
#include "tribo/dem/charge_mechanisms.hpp"

namespace tribo::calibration::detail {

namespace {

std::string Percent(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), v >= 10.0 ? "%.0f" : "%.1f", v);
  return text;
}

}  // namespace

std::string Num(double v, int digits) {
  std::ostringstream s;
  s.precision(digits);
  s << v;
  return s.str();
}

std::string RangeText(std::vector<double> v, const std::string& unit) {
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  if (v.size() == 1) return Num(v[0]) + unit;
  std::string s;
  for (std::size_t k = 0; k < v.size(); ++k) s += (k ? ", " : "") + Num(v[k]);
  return s + unit;
}

// The mismatch in words, from the significant cells (|z| > 3) of the map.
std::string LocationText(const Layout& L, const std::vector<ResidualCell>& map) {
  std::vector<double> all_mass = L.mass;
  std::sort(all_mass.begin(), all_mass.end());
  all_mass.erase(std::unique(all_mass.begin(), all_mass.end()), all_mass.end());
  std::string out;
  std::vector<std::string> agree;
  const std::pair<const char*, const char*> phases[] = {
      {"start", "early"}, {"rise", "during the rise"}, {"plateau", "on the plateau"}};
  for (const auto& [phase, phrase] : phases) {
    bool any_cell = false, flagged = false;
    for (const int sign : {1, -1}) {
      std::vector<double> rh, mass, rel;
      for (const auto& c : map) {
        if (c.phase != phase) continue;
        any_cell = true;
        if (std::abs(c.z) > 3.0 && (c.mean_relative > 0) == (sign > 0)) {
          rh.push_back(c.rh_percent);
          mass.push_back(c.mass_loading_g);
          rel.push_back(100.0 * std::abs(c.mean_relative));
        }
      }
      if (rh.empty()) continue;
      flagged = true;
      std::sort(rel.begin(), rel.end());
      std::vector<double> m = mass;
      std::sort(m.begin(), m.end());
      m.erase(std::unique(m.begin(), m.end()), m.end());
      out += std::string(out.empty() ? "" : "; ") + phrase + " at RH " + RangeText(rh, " %") + ", the model's |q/m| is " +
             (sign > 0 ? "above" : "below") + " the readings by " +
             (std::round(rel.front()) == std::round(rel.back()) ? Percent(rel.back())
                                                                 : Percent(rel.front()) + "-" + Percent(rel.back())) +
             " % of the series' largest reading" +
             (m.size() == all_mass.size() && all_mass.size() > 1 ? " at every mass loading"
                                                                 : " at mass loading " + RangeText(m, " g"));
    }
    if (any_cell && !flagged) agree.push_back(phase);
  }
  if (out.empty()) return "";
  if (!agree.empty()) {
    out += "; the ";
    for (std::size_t k = 0; k < agree.size(); ++k) out += (k ? (k + 1 == agree.size() ? " and " : ", ") : "") + agree[k];
    out += " readings agree";
  }
  out[0] = static_cast<char>(std::toupper(out[0]));
  return out + ".";
}

std::string SignatureOf(const std::string& keyword) {
  if (const dem::MechanismSpec* spec = dem::FindMechanism(keyword)) return spec->signature;
  if (const MechanicsSpec* spec = FindMechanics(keyword)) return spec->signature;
  return keyword;
}

std::string ParameterText(const CandidateFit& fit) {
  std::string s;
  for (const auto& p : fit.parameters) {
    s += (s.empty() ? "" : "; ") + p.mechanism + "." + p.name;
    if (!std::isnan(p.rh_percent)) s += " at RH " + Num(p.rh_percent) + " %";
    s += " = " + Num(p.value, 4);
    if (p.at_bound) {
      s += " (at the bound of [" + Num(p.lower) + ", " + Num(p.upper) + "]: not resolved)";
    } else if (p.no_effect) {
      s += " (no effect on the readings there: not resolved)";
    } else if (std::isfinite(p.standard_error)) {
      s += " +- " + Num(p.standard_error, 2) + (p.from_profile ? " (from the chi^2 profile)" : "");
      if (std::isfinite(p.range_2se_lower))
        s += " (2-SE profile range " + Num(p.range_2se_lower) + (p.range_open_lower ? " (the bound)" : "") + " to " +
             Num(p.range_2se_upper) + (p.range_open_upper ? " (the bound)" : "") + ")";
    }
  }
  return s.empty() ? "no parameters" : s;
}

std::string DeltaPhiText(const CandidateFit& fit) {
  std::string s;
  for (std::size_t h = 0; h < fit.rh_percent.size(); ++h)
    s += (h ? ", " : "") + Num(fit.delta_phi_eV[h], 4) + (std::isfinite(fit.delta_phi_se_eV[h]) ? " +- " + Num(fit.delta_phi_se_eV[h], 2) : "");
  return s + " eV at RH " + RangeText(fit.rh_percent, " %");
}

// The packings' part of sigma, in words.
std::string PackingText(const ReadingWeights& w, const CandidateFit& baseline) {
  if (w.packing_sigma_uC_per_kg.empty())
    return ", one packing per bed condition (the packings' scatter is not in sigma; --realizations K >= 2 measures it "
           "and adds it)";
  std::vector<double> rel;
  for (std::size_t i = 0; i < w.packing_sigma_uC_per_kg.size() && i < baseline.predicted_uC_per_kg.size(); ++i)
    if (baseline.predicted_uC_per_kg[i] != 0.0)
      rel.push_back(w.packing_sigma_uC_per_kg[i] / std::abs(baseline.predicted_uC_per_kg[i]));
  std::sort(rel.begin(), rel.end());
  return ", with the scatter over " + std::to_string(w.realizations) +
         " packings added in quadrature (median " + Num(rel.empty() ? 0.0 : 100.0 * rel[rel.size() / 2], 2) +
         " % of |q/m|)";
}

std::string SigmaScaleText(const SigmaScale& s) {
  return "Birge ratio " + Num(s.birge_ratio, 3) + ", 95 % interval " + Num(s.lower, 3) + "-" + Num(s.upper, 3);
}

void ExplainVerdict(const Layout& L, const Detection& detection, int attempt, const DiagnosisOptions& options,
                    DiagnosisReport& report) {
  const CandidateFit& b = report.baseline;
  const std::string test = options.sigma_trusted ? "likelihood-ratio p = " : "F-test p = ";
  const SigmaScale& scale = report.sigma_scale;
  if (!options.sigma_trusted && scale.underestimated())
    report.sigma_note = "the uncertainties look underestimated by about " + Num(scale.birge_ratio, 2) + "x (" +
                        SigmaScaleText(scale) + ")";
  else if (!options.sigma_trusted && scale.overestimated())
    report.sigma_note = "the uncertainties look overestimated: the residuals are about " + Num(scale.birge_ratio, 2) +
                        " times the quoted sigma (" + SigmaScaleText(scale) + ")";
  if (report.verdict == Verdict::kNoMissingPhysics) {
    const std::string best =
        report.candidates.empty()
            ? std::string("none")
            : report.candidates.front().name + ", " + test + Num(ImprovementPValue(report.candidates.front(), options), 2);
    if (detection.sigma_only) {
      report.headline = "No physics indicated: the baseline's residuals carry no structure, but chi^2/dof is " +
                        Num(b.reduced_chi2(), 3) + " (p = " + Num(b.p_value, 2) + "): " +
                        (report.sigma_note.empty() ? "the uncertainties look underestimated" : report.sigma_note);
      report.reasoning = "Every structure test of the baseline's residuals reads chance (smallest p = " +
                         Num(std::min_element(report.structure.begin(), report.structure.end(),
                                              [](const StructureTest& a, const StructureTest& c) {
                                                return a.p_value < c.p_value;
                                              })->p_value, 2) +
                         ", against " + Num(options.structure_significance, 2) + " over " +
                         std::to_string(report.structure.size()) +
                         " tests), and no mechanism improves the fit beyond chance with the sigma's common scale free "
                         "(best: " + best + ", against " + Num(detection.bonferroni, 2) + " after " +
                         std::to_string(detection.mechanisms_tried) +
                         " mechanisms). Missing physics leaves structured residuals; a common error in sigma leaves "
                         "white ones. With --sigma trusted the misfit counts as a mismatch.";
      return;
    }
    report.headline = "No missing physics detected: the baseline fits within the uncertainties (chi^2/dof " +
                      Num(b.reduced_chi2()) + ", p = " + Num(b.p_value, 2) + ")";
    report.reasoning = "No mechanism improves the fit beyond chance (best: " + best + ", against " +
                       Num(detection.bonferroni, 2) + " after " + std::to_string(detection.mechanisms_tried) +
                       " mechanisms).";
    if (!report.sigma_note.empty()) report.reasoning += " Note: " + report.sigma_note + ".";
    return;
  }
  const int chosen = attempt;
  const CandidateFit& c = report.candidates[static_cast<std::size_t>(chosen)];
  if (report.verdict == Verdict::kNotExplained) {
    report.headline = "Mismatch located, not explained by the library: the best attempt, " + c.name +
                      ", leaves chi^2/dof " + Num(c.reduced_chi2()) + " (p = " + Num(c.p_value, 2) + ")" +
                      (options.sigma_trusted ? "" : " with structured residuals");
    report.reasoning = "No mechanism of the library, alone or in the pairs tried, brings chi^2 within the "
                       "uncertainties (p >= " + Num(options.acceptable_p_value, 2) + "). Best attempt " + c.name + ": " +
                       ParameterText(c) + "; chi^2/dof " + Num(b.reduced_chi2()) + " -> " + Num(c.reduced_chi2()) + ".";
    return;
  }
  // Which kind of physics: the charging, or the bed's mechanics.
  report.headline = std::string("Missing physics (") + (c.kind == "mechanics" ? "the bed's mechanics" : "charging") +
                    "): " + c.name + " (chi^2/dof " + Num(b.reduced_chi2()) + " -> " +
                    Num(c.reduced_chi2()) + ")";
  if (c.p_value < options.acceptable_p_value && !report.sigma_note.empty())
    report.headline += "; its residuals carry no structure, so " + report.sigma_note;
  if (!report.equally_good.empty()) {
    const auto& o = report.candidates[static_cast<std::size_t>(report.equally_good.front())];
    report.headline += "; " + o.name + " explains it about as well (AICc " + Num(o.aicc - c.aicc, 2) + " higher)";
    // Where their predictions part most, in sigma.
    std::size_t at = 0;
    double most = -1.0;
    for (std::size_t i = 0; i < L.n(); ++i) {
      const double d = std::abs(c.predicted_uC_per_kg[i] - o.predicted_uC_per_kg[i]) / L.sigma[i];
      if (d > most) {
        most = d;
        at = i;
      }
    }
    const auto& times = L.times[static_cast<std::size_t>(L.c[at])];
    std::vector<double> masses = L.mass;
    std::sort(masses.begin(), masses.end());
    std::string where = "at RH " + Num(L.rh[static_cast<std::size_t>(L.h[at])]) + " %, " + Num(L.mass[at]) + " g, " +
                        Num(L.time[at]) + " s their predictions differ most (" + Num(most, 2) + " sigma)";
    std::string how = "repeated readings there";
    if (L.time[at] == times.back()) how += ", or longer vibration times, where they part further";
    if (L.mass[at] == masses.front() || L.mass[at] == masses.back())
      how += std::string(", or a mass loading beyond ") + Num(L.mass[at]) + " g";
    report.distinguishing_measurement = where + ": " + how + " would tell " + c.name + " and " + o.name + " apart";
  }
  std::string why;
  for (const auto& k : c.mechanisms) {
    const std::string signature = SignatureOf(k);
    why += (why.empty() ? "" : " And ") + std::string(1, static_cast<char>(std::toupper(signature[0]))) +
           signature.substr(1) + ".";
  }
  report.reasoning = why +
                     " Fitted: " + ParameterText(c) + ". Delta phi " + DeltaPhiText(c) + " (baseline: " +
                     DeltaPhiText(b) + "). chi^2/dof " + Num(b.reduced_chi2()) + " -> " + Num(c.reduced_chi2()) +
                     ", AICc " + Num(b.aicc - c.aicc, 3) + " lower than the baseline's" +
                     (report.candidates.size() > 1
                          ? ", " + Num((chosen == 0 ? report.candidates[1].aicc : report.candidates[0].aicc) - c.aicc, 3) +
                                " to the " + (chosen == 0 ? "runner-up (" + report.candidates[1].name + ")"
                                                          : "best (" + report.candidates[0].name + ")")
                          : std::string()) +
                     ", " + test + Num(ImprovementPValue(c, options), 2) + ", held-out error " +
                     Num(b.held_out_rms_sigma) + " -> " + Num(c.held_out_rms_sigma) + " sigma RMS.";
}

std::vector<std::string> ReportLines(const std::string& source, const DiagnosisReport& report,
                                     const Detection& detection, const DiagnosisOptions& options) {
  const CandidateFit& b = report.baseline;
  std::vector<std::string> t;
  t.push_back("tribocal diagnose: " + source);
  t.push_back("");
  t.push_back(report.headline + ".");
  t.push_back("");
  const ReadingWeights& w = report.weights;
  auto reading_line = [](const BadReadingEntry& r) {
    return "  line " + std::to_string(r.line) + " (RH " + Num(r.rh_percent) + " %, " + Num(r.mass_loading_g) + " g, " +
           Num(r.time_s) + " s): q/m " + Num(r.q_per_m_uC_per_kg, 4) + " uC/kg, model " +
           Num(r.predicted_uC_per_kg, 4) + ", z = " + Num(r.z, 3);
  };
  t.push_back(std::string("Uncertainties: ") +
              (w.pooled ? "sigma of each mean from the variance law pooled over the replicates of every condition, " +
                              w.pooled->Describe() + " (not each condition's standard error, whose 1-2 degrees of "
                              "freedom would make a correct model fail)"
                        : "the table's sigma") +
              PackingText(report.weights, report.baseline) +
              (options.sigma_trusted ? "; taken as exact (--sigma trusted)."
                                     : "; their common scale is free (a mechanism is named only when its F-test "
                                       "passes), " + SigmaScaleText(report.sigma_scale) + " for the model the verdict rests on."));
  if (!report.packing_warning.empty()) t.push_back("Warning: " + report.packing_warning + ".");
  if (!report.bad_readings.empty()) {
    t.push_back("Bad readings set aside (|z| beyond " +
                Num(BadReadingThreshold(static_cast<int>(w.weighed.size()), options.bad_reading_significance), 3) +
                ", the Bonferroni-normal threshold for " + std::to_string(w.weighed.size()) +
                " readings); the verdict above is without them (--keep-all keeps them):");
    for (const auto& r : report.bad_readings)
      t.push_back(reading_line(r));
    t.push_back("  With every reading weighed: " + report.with_every_reading + ".");
  }
  if (!report.bad_readings_kept.empty()) {
    t.push_back("Readings beyond the bad-reading threshold, " + report.bad_readings_note + ":");
    for (const auto& r : report.bad_readings_kept)
      t.push_back(reading_line(r));
  }
  t.push_back("Baseline: Delta phi " + DeltaPhiText(b) + "; chi^2 " + Num(b.chi2, 4) + " for " +
              std::to_string(b.readings - b.fitted) + " degrees of freedom (chi^2/dof " + Num(b.reduced_chi2()) +
              ", p = " + Num(b.p_value, 2) + "); held-out-mass error " + Num(b.held_out_rms_sigma) + " sigma RMS.");
  t.push_back("Residual structure (baseline):");
  for (const auto& s : report.structure)
    t.push_back("  " + s.name + ": statistic " + Num(s.statistic) + ", p = " + Num(s.p_value, 2));
  t.push_back(report.location.empty() ? "Location: no cell of RH x mass loading x phase departs beyond 3 sigma."
                                      : "Location: " + report.location);
  t.push_back("");
  t.push_back(report.reasoning);
  if (!report.distinguishing_measurement.empty()) t.push_back("To tell them apart: " + report.distinguishing_measurement + ".");
  t.push_back("");
  t.push_back("Candidates (by AICc): name, chi^2/dof, p, dAICc to the baseline, BIC, LRT p, F-test p, held-out sigma RMS");
  for (const auto& c : report.candidates)
    t.push_back("  " + c.name + ": " + Num(c.reduced_chi2()) + ", " + Num(c.p_value, 2) + ", " + Num(c.aicc - b.aicc, 4) +
                ", " + Num(c.bic, 5) + ", " + Num(c.lrt_p_value, 2) + ", " + Num(c.f_p_value, 2) + ", " +
                Num(c.held_out_rms_sigma));
  if (!report.pairs_tried && options.pairs)
    t.push_back(detection.detected ? "  (pairs not tried: the best single mechanism fits within the uncertainties, p >= " +
                                         Num(options.pairs_below_p_value, 2) + ")"
                                   : "  (pairs not tried: no mismatch detected)");
  if (!report.undetectable.empty()) {
    t.push_back("");
    t.push_back("This table could not have revealed (against the baseline):");
    for (std::size_t k = 0; k < report.undetectable.size(); ++k)
      t.push_back("  " + report.undetectable[k] + ": " + report.undetectable_reason[k]);
  }
  if (!report.masked.empty()) {
    t.push_back("");
    t.push_back("Nor, against the chosen model (a second mechanism could hide under it and bias its parameters):");
    for (std::size_t k = 0; k < report.masked.size(); ++k)
      t.push_back("  " + report.masked[k] + ": " + report.masked_reason[k]);
  }
  return t;
}

}  // namespace tribo::calibration::detail
