// The diagnosis's error rates (issue 27, "Rates, not single draws"): many
// noise draws of the same clean q/m series, each diagnosed, counted into a
// confusion matrix of false alarms, misidentifications and detections.
//
// The clean series are the reduced model's replays on records of another
// packing than the diagnosing bed's (insertion seed + 100) and another
// thread count (1 against the diagnosing model's 2), at three Delta phi(RH)
// curves and three grids, with each mechanism of the library at two effect
// sizes. So no table shares the contact history of the model that
// diagnoses it. Noise is drawn by calibration::DrawLaboratoryTable (3 %
// relative, 0.05 uC/kg floor), also with the laboratory's stressors: sigma
// quoted 1.5x too small and too large, one reading 8 sigma off, and 3
// replicates without a sigma column.
//
// Every diagnosis appends one line to --out (CSV); a rerun skips the draws
// already there, so a long run can be split (--max-minutes stops it cleanly)
// and the summary is always of every line. The held-out error is not
// computed (the verdict does not use it) and there is no fidelity check.
//
//   build/release/bench/diagnosis_rates [--config data/configs/calibration_bed.toml]
//       [--out results/diagnosis_rates.csv] [--cache results/diagnosis_rates_records]
//       [--null-draws 100] [--stressor-draws 30] [--mechanism-draws 20]
//       [--cases a,b] [--max-minutes M] [--summary-only] [--effects] [--threads 2]
//
// --effects prints each case's effect instead: the baseline's chi^2 on its
// clean series with the noise's sigma (how far the truth is from the
// baseline for an average draw), and that of the true mechanism fitted.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "bench_support.hpp"
#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/forward_runs.hpp"
#include "tribo/calibration/laboratory_noise.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"
#include "tribo/calibration/run_group.hpp"
#include "tribo/calibration/statistics.hpp"
#include "tribo/calibration/text.hpp"

namespace {

using namespace tribo;
using namespace tribo::calibration;
namespace fs = std::filesystem;

// A table's layout: humidities, mass loadings, experiment times.
struct Grid {
  std::string name;
  std::vector<double> rh, mass, time;
};

// A Delta phi(RH) curve, linear between its knots.
struct Curve {
  std::string name;
  std::vector<double> rh, phi;
  double At(double x) const {
    if (x <= rh.front()) return phi.front();
    for (std::size_t k = 1; k < rh.size(); ++k)
      if (x <= rh[k]) return phi[k - 1] + (phi[k] - phi[k - 1]) * (x - rh[k - 1]) / (rh[k] - rh[k - 1]);
    return phi.back();
  }
};

// One case of the matrix: its truth (no mechanism for a null), grid, curve,
// the noise drawn on it and its number of draws.
struct Case {
  std::string name, kind;  // kind: "null", "stressor", "mechanism"
  std::string expected;    // the mechanism's keyword ("" for none)
  std::string size;        // "clear", "near limit" (mechanisms)
  const Grid* grid = nullptr;
  const Curve* curve = nullptr;
  std::function<std::vector<dem::MechanismSetting>(double rh)> truth;  // at one humidity
  LaboratoryNoise noise;
  int draws = 0;
};

dem::MechanismSetting Setting(const std::string& keyword, std::vector<double> values) {
  dem::MechanismSetting s;
  s.keyword = keyword;
  for (const double v : values) s.parameters.push_back(dem::HumidityDependent::Constant(v));
  return s;
}

// The clean readings of a case: the truth replayed on the truth model's records.
std::vector<Measurement> CleanRows(const Case& c, const ReducedChargingModel& truth) {
  std::vector<Measurement> rows;
  int line = 1;
  for (const double rh : c.grid->rh) {
    const std::vector<dem::MechanismSetting> settings = c.truth ? c.truth(rh) : std::vector<dem::MechanismSetting>{};
    const dem::ChargeMechanisms mechanisms(dem::MakeSubModels(settings, rh));
    for (const double mass : c.grid->mass) {
      const BedCondition condition{mass, 0.0, 0.0};
      const ChargingResponse r = truth.Series(condition, c.curve->At(rh), mechanisms).AsResponse();
      for (const double t : c.grid->time) {
        Measurement m;
        m.rh_percent = rh;
        m.mass_loading_g = mass;
        m.time_s = t;
        m.q_per_m_uC_per_kg = r.At(t);
        m.sigma_uC_per_kg = 1.0;
        m.line = ++line;
        rows.push_back(m);
      }
    }
  }
  return rows;
}

// The reduced model of a bed config at the given masses, its records made
// (or taken from `cache`) by the calibration's own bed runs.
std::unique_ptr<ForwardModel> RecordModel(const std::string& config_text, const std::vector<double>& masses,
                                          double longest_time_s, int threads, const fs::path& work,
                                          const std::string& name, const std::string& cache) {
  fs::create_directories(work);
  const fs::path config = work / (name + ".toml"), table = work / (name + "_conditions.csv");
  std::ofstream(config) << config_text;
  std::ofstream t(table);
  t << "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n";
  for (const double m : masses) t << "50," << RoundTripText(m) << "," << RoundTripText(longest_time_s) << ",1,1\n";
  t.close();
  CalibrationRequest request;
  request.table_path = table.string();
  request.config_path = config.string();
  request.cache_directory = cache;
  request.threads = threads;
  request.forward_model = "reduced";
  request.build_id = "diagnosis_rates";
  NoProgress progress;
  PreparedCalibration run = PrepareCalibration(request, RunGroup::World(), progress);
  return std::move(run.forward.model);
}

std::string Outcome(const Case& c, const DiagnosisReport& r) {
  if (r.verdict == Verdict::kNoMissingPhysics) return c.expected.empty() ? "clean" : "missed";
  if (r.verdict == Verdict::kNotExplained) return "not_explained";
  const CandidateFit& chosen = r.candidates[static_cast<std::size_t>(r.chosen)];
  if (c.expected.empty()) return "false_alarm";
  auto holds = [&](const CandidateFit& f) {
    return std::find(f.mechanisms.begin(), f.mechanisms.end(), c.expected) != f.mechanisms.end();
  };
  if (holds(chosen)) return "correct";
  // Another mechanism chosen, with the truth named as explaining it about as well.
  for (const int k : r.equally_good)
    if (holds(r.candidates[static_cast<std::size_t>(k)])) return "ambiguous";
  return "misidentified";
}

struct Tally {
  std::map<std::string, int> outcomes;
  int draws = 0;
  double seconds = 0.0;
  std::vector<double> times;
};

std::string Rate(int k, int n) {
  if (n == 0) return "–";
  const RateInterval ci = ClopperPearson(k, n);
  char text[96];
  std::snprintf(text, sizeof(text), "%d/%d = %.1f %% [%.1f, %.1f]", k, n, 100.0 * k / n, 100.0 * ci.lower,
                100.0 * ci.upper);
  return text;
}

}  // namespace

int main(int argc, char** argv) {
  std::string config_path = "data/configs/calibration_bed.toml", out_path = "results/diagnosis_rates.csv",
              cache = "results/diagnosis_rates_records";
  int null_draws = 100, stressor_draws = 30, mechanism_draws = 20, threads = 2;
  double max_minutes = 0.0;
  bool summary_only = false, effects = false;
  std::set<std::string> only;
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    auto value = [&]() -> std::string {
      if (k + 1 >= argc) {
        std::fprintf(stderr, "diagnosis_rates: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++k];
    };
    if (a == "--config") config_path = value();
    else if (a == "--out") out_path = value();
    else if (a == "--cache") cache = value();
    else if (a == "--null-draws") null_draws = bench::ParseNumber<int>(argv[0], a, value());
    else if (a == "--stressor-draws") stressor_draws = bench::ParseNumber<int>(argv[0], a, value());
    else if (a == "--mechanism-draws") mechanism_draws = bench::ParseNumber<int>(argv[0], a, value());
    else if (a == "--threads") threads = bench::ParseNumber<int>(argv[0], a, value());
    else if (a == "--max-minutes") max_minutes = bench::ParseNumber<double>(argv[0], a, value());
    else if (a == "--summary-only") summary_only = true;
    else if (a == "--effects") effects = true;
    else if (a == "--cases") {
      std::stringstream list(value());
      for (std::string item; std::getline(list, item, ',');) only.insert(item);
    } else {
      std::fprintf(stderr, "diagnosis_rates: unknown option %s\n", a.c_str());
      return 2;
    }
  }

  // Three grids and three curves, none the bundled table's grid.
  const Grid g1{"G1", {10, 30, 50, 70, 90}, {0.25, 0.5}, {10, 20, 30, 40, 50}};
  const Grid g2{"G2", {20, 50, 80}, {0.25, 0.5}, {5, 15, 25, 35, 45}};
  const Grid g3{"G3", {15, 40, 65, 90}, {0.25, 0.5}, {8, 16, 24, 32, 40, 48}};
  const Curve bundled{"bundled", {0, 10, 30, 50, 70, 90, 100}, {0.82, 0.80, 0.72, 0.56, 0.36, 0.22, 0.18}};
  const Curve linear{"linear", {0, 100}, {0.65, 0.3}};
  const Curve step{"step", {0, 40, 55, 70, 100}, {0.9, 0.88, 0.6, 0.42, 0.4}};

  std::vector<Case> cases;
  auto add = [&](Case c) { cases.push_back(std::move(c)); };
  LaboratoryNoise lab;  // 3 % relative, 0.05 uC/kg floor
  add({"null G1 bundled", "null", "", "", &g1, &bundled, {}, lab, null_draws});
  add({"null G2 linear", "null", "", "", &g2, &linear, {}, lab, null_draws});
  add({"null G3 step", "null", "", "", &g3, &step, {}, lab, null_draws});
  {
    LaboratoryNoise s = lab;
    s.quoted_sigma_factor = 1.0 / 1.5;
    add({"null G1 / sigma quoted 1.5x small", "stressor", "", "", &g1, &bundled, {}, s, stressor_draws});
    s.quoted_sigma_factor = 1.5;
    add({"null G1 / sigma quoted 1.5x large", "stressor", "", "", &g1, &bundled, {}, s, stressor_draws});
    s = lab;
    s.bad_readings = 1;
    add({"null G1 / one reading 8 sigma off", "stressor", "", "", &g1, &bundled, {}, s, stressor_draws});
    s = lab;
    s.replicates = 3;
    add({"null G1 / 3 replicates without sigma", "stressor", "", "", &g1, &bundled, {}, s, stressor_draws});
  }
  auto mechanism = [&](const std::string& keyword, const std::string& size,
                       std::function<std::vector<dem::MechanismSetting>(double)> truth) {
    add({keyword + " (" + size + ")", "mechanism", keyword, size, &g1, &bundled, std::move(truth), lab,
         mechanism_draws});
  };
  mechanism("leakage", "clear: tau 1000 exp(-RH/25) s", [](double rh) { return std::vector{Setting("leakage", {1000.0 * std::exp(-rh / 25.0)})}; });
  mechanism("leakage", "near limit: tau 3000 exp(-RH/25) s", [](double rh) { return std::vector{Setting("leakage", {3000.0 * std::exp(-rh / 25.0)})}; });
  mechanism("wall_relaxation", "clear: tau_w 25 s", [](double) { return std::vector{Setting("wall_relaxation", {25.0})}; });
  mechanism("wall_relaxation", "near limit: tau_w 100 s", [](double) { return std::vector{Setting("wall_relaxation", {100.0})}; });
  mechanism("breakdown", "clear: E_bd 4e5 V/m", [](double) { return std::vector{Setting("breakdown", {4.0e5})}; });
  mechanism("breakdown", "near limit: E_bd 6e5 V/m", [](double) { return std::vector{Setting("breakdown", {6.0e5})}; });
  mechanism("initial_charge", "clear: 2 uC/kg", [](double) { return std::vector{Setting("initial_charge", {2.0, 0.0, 1.0})}; });
  mechanism("initial_charge", "near limit: 0.3 uC/kg", [](double) { return std::vector{Setting("initial_charge", {0.3, 0.0, 1.0})}; });
  mechanism("wall_adhesion", "hold ratio 0.003", [](double) { return std::vector{Setting("wall_adhesion", {0.003})}; });
  mechanism("wall_adhesion", "hold ratio 0.03", [](double) { return std::vector{Setting("wall_adhesion", {0.03})}; });
  mechanism("new_area_only", "on", [](double) { return std::vector{Setting("new_area_only", {})}; });
  mechanism("rough_contact", "clear: gamma 2.5", [](double) { return std::vector{Setting("rough_contact", {2.5, 1.0e-6})}; });
  mechanism("rough_contact", "near limit: gamma 1.45", [](double) { return std::vector{Setting("rough_contact", {1.45, 1.0e-6})}; });
  mechanism("wall_contamination", "clear: f_c 0.5 n_c 3000", [](double) { return std::vector{Setting("wall_contamination", {0.5, 3000.0})}; });
  mechanism("wall_contamination", "near limit: f_c 0.08 n_c 3000", [](double) { return std::vector{Setting("wall_contamination", {0.08, 3000.0})}; });

  // --cases: by name, mechanism keyword or kind ("null", "stressor", "mechanism").
  auto selected = [&](const Case& c) {
    return only.empty() || only.count(c.name) || only.count(c.expected) || only.count(c.kind);
  };

  // What is already measured.
  std::map<std::string, Tally> tally;
  std::set<std::pair<std::string, int>> done;
  if (std::ifstream in(out_path); in) {
    std::string line;
    std::getline(in, line);  // header
    while (std::getline(in, line)) {
      std::vector<std::string> f;
      std::stringstream s(line);
      for (std::string item; std::getline(s, item, ',');) f.push_back(item);
      if (f.size() < 7) continue;
      done.insert({f[0], std::stoi(f[1])});
      Tally& t = tally[f[0]];
      ++t.outcomes[f[3]];
      ++t.draws;
      t.times.push_back(std::stod(f[6]));
    }
  }

  if (!summary_only) {
    std::ifstream config_in(config_path);
    if (!config_in) {
      std::fprintf(stderr, "diagnosis_rates: cannot read %s\n", config_path.c_str());
      return 2;
    }
    std::stringstream buffer;
    buffer << config_in.rdbuf();
    const std::string config_text = buffer.str();
    // The truth's packing: the config's insertion seed + 100.
    std::smatch seed_match;
    const std::regex seed_line(R"((^|\n)seed\s*=\s*(\d+))");
    if (!std::regex_search(config_text, seed_match, seed_line)) {
      std::fprintf(stderr, "diagnosis_rates: %s has no insertion seed\n", config_path.c_str());
      return 2;
    }
    const long seed = std::stol(seed_match[2]);
    const std::string truth_text = std::regex_replace(config_text, seed_line, "$1seed = " + std::to_string(seed + 100),
                                                      std::regex_constants::format_first_only);
    double longest = 0.0;
    std::vector<double> masses;
    for (const Grid* g : {&g1, &g2, &g3}) {
      longest = std::max(longest, g->time.back());
      for (const double m : g->mass)
        if (std::find(masses.begin(), masses.end(), m) == masses.end()) masses.push_back(m);
    }
    const fs::path work = fs::path(out_path).parent_path().empty() ? fs::path(".") : fs::path(out_path).parent_path();
    std::printf("diagnosis_rates: records of %s (seed %ld, %d threads) and of its seed %ld (1 thread)\n",
                config_path.c_str(), seed, threads, seed + 100);
    std::fflush(stdout);
    const auto diagnosing =
        RecordModel(config_text, masses, longest, threads, work / "diagnosis_rates_configs", "diagnosing", cache);
    const auto truth =
        RecordModel(truth_text, masses, longest, 1, work / "diagnosis_rates_configs", "truth", cache);
    const auto& model = dynamic_cast<const ReducedChargingModel&>(*diagnosing);
    const auto& truth_model = dynamic_cast<const ReducedChargingModel&>(*truth);

    if (effects) {
      // The effect of each case's truth: the baseline's chi^2 on its clean
      // series with the noise's sigma (the noncentrality an average draw adds).
      DiagnosisOptions clean_options;
      clean_options.threads = threads;
      clean_options.held_out = false;
      clean_options.pairs = false;
      clean_options.keep_all = true;
      for (const Case& c : cases) {
        if (!selected(c)) continue;
        ExperimentTable t;
        t.source = c.name;
        t.rows = CleanRows(c, truth_model);
        for (auto& m : t.rows) m.sigma_uC_per_kg = std::max(c.noise.relative * std::abs(m.q_per_m_uC_per_kg), c.noise.floor_uC_per_kg);
        if (!c.expected.empty()) clean_options.mechanisms = {c.expected};
        const DiagnosisReport r = Diagnose(t, model, clean_options);
        std::printf("%s: %zu readings, baseline chi^2 %.1f on the clean series%s\n", c.name.c_str(), t.rows.size(),
                    r.baseline.chi2,
                    r.candidates.empty() ? "" : (", " + r.candidates.front().name + " " + RoundTripText(std::round(r.candidates.front().chi2 * 10) / 10)).c_str());
      }
      return 0;
    }
    const bool fresh = !fs::exists(out_path);
    std::ofstream out(out_path, std::ios::app);
    if (fresh) out << "case,draw,verdict,outcome,chosen,bad_readings_set_aside,seconds,birge_ratio\n";
    const auto start = bench::Clock::now();
    DiagnosisOptions options;
    options.threads = threads;
    options.held_out = false;
    bool stopped = false;
    for (const Case& c : cases) {
      if (!selected(c)) continue;
      const std::vector<Measurement> clean = CleanRows(c, truth_model);
      for (int d = 0; d < c.draws && !stopped; ++d) {
        if (done.count({c.name, d})) continue;
        if (max_minutes > 0.0 && bench::Seconds(start, bench::Clock::now()) > 60.0 * max_minutes) {
          stopped = true;
          break;
        }
        const std::uint64_t seed_of_draw = 1000003ull * static_cast<std::uint64_t>(d + 1) + std::hash<std::string>{}(c.name) % 1000;
        LaboratoryTable lab_table = DrawLaboratoryTable(clean, c.noise, seed_of_draw);
        lab_table.table.source = c.name;
        const auto t0 = bench::Clock::now();
        const DiagnosisReport r = Diagnose(lab_table.table, model, options);
        const double seconds = bench::Seconds(t0, bench::Clock::now());
        const std::string outcome = Outcome(c, r);
        const std::string chosen = r.chosen >= 0 ? r.candidates[static_cast<std::size_t>(r.chosen)].name : "";
        out << c.name << "," << d << "," << VerdictName(r.verdict) << "," << outcome << "," << chosen << ","
            << r.bad_readings.size() << "," << seconds << "," << r.sigma_scale.birge_ratio << "\n";
        out.flush();
        Tally& t = tally[c.name];
        ++t.outcomes[outcome];
        ++t.draws;
        t.times.push_back(seconds);
        std::printf("%s, draw %d: %s (%s) %.1f s\n", c.name.c_str(), d, outcome.c_str(), chosen.c_str(), seconds);
        std::fflush(stdout);
      }
    }
    if (stopped) std::printf("diagnosis_rates: stopped after %.0f minutes; run again to go on\n", max_minutes);
  }

  // The matrix, from every line of --out.
  std::printf("\n| case | draws | no physics | named right | named another (the truth as good) | misidentified | not explained | median s |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  std::vector<double> all_times;
  for (const Case& c : cases) {
    const auto it = tally.find(c.name);
    if (it == tally.end()) continue;
    const Tally& t = it->second;
    auto n = [&](const char* k) {
      const auto o = t.outcomes.find(k);
      return o == t.outcomes.end() ? 0 : o->second;
    };
    const int clean = n("clean") + n("missed");
    const int alarms = n("false_alarm");
    std::printf("| %s | %d | %s | %s | %s | %s | %s | %.1f |\n", c.name.c_str(), t.draws, Rate(clean, t.draws).c_str(),
                c.expected.empty() ? "–" : Rate(n("correct"), t.draws).c_str(),
                c.expected.empty() ? "–" : Rate(n("ambiguous"), t.draws).c_str(),
                Rate(c.expected.empty() ? alarms : n("misidentified"), t.draws).c_str(),
                Rate(n("not_explained"), t.draws).c_str(), bench::Median(t.times));
    all_times.insert(all_times.end(), t.times.begin(), t.times.end());
  }
  std::printf("\nmedian time of one diagnosis with the records in memory: %.2f s over %zu (target 10 s)\n",
              bench::Median(all_times), all_times.size());
  return 0;
}
