// Benchmark of the reduced forward model (issue 14: "one evaluation of the
// bundled table, all its conditions and times, baseline plus any one
// mechanism, in at most 50 ms on one core once the records exist"; the
// figure against one coupled-DEM run of the same conditions).
//
// 1. For each bed condition of the table, the coupled DEM at 1 eV with its
//    charge record (data/configs/calibration_bed.toml, --threads), timed, or
//    the record from --cache when it is there (then the DEM is timed on a
//    plain run without recording, unless --no-dem); and the record of an
//    initial charge's relaxation (SimulateRelaxationRecord, not timed).
// 2. One evaluation of the table: q/m at every reading (each humidity's
//    Delta phi from the bed's [charging.humidity_curve]), i.e. a replay of
//    every (humidity, condition), for the baseline and for each mechanism
//    at a moderate setting; one core; median of --repeats
//    (ReducedChargingModel::SeriesAt: every humidity of a condition at once).
//    "baseline (linear)" is the fit's path: the 1 eV replay scaled.
//
//   build/release/bench/reduced_model_bench [--table data/tables/default_experiment.csv]
//       [--config data/configs/calibration_bed.toml] [--threads 2] [--repeats 7] [--cache DIR] [--no-dem]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "bench_support.hpp"
#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"
#include "tribo/dem/bed_config.hpp"

namespace {

using namespace tribo;
using bench::Clock;
using bench::Median;
using bench::Seconds;

struct Args {
  std::string table = "data/tables/default_experiment.csv";
  std::string config = "data/configs/calibration_bed.toml";
  int threads = 2;
  int repeats = 7;
  std::string cache;
  bool dem = true;
};

Args Parse(int argc, char** argv) {
  Args a;
  for (int k = 1; k < argc; ++k) {
    const std::string s = argv[k];
    auto next = [&]() -> std::string {
      if (k + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", s.c_str());
        std::exit(2);
      }
      return argv[++k];
    };
    if (s == "--table") a.table = next();
    else if (s == "--config") a.config = next();
    else if (s == "--threads") a.threads = bench::ParseNumber<int>("reduced_model_bench", s, next());
    else if (s == "--repeats") a.repeats = bench::ParseNumber<int>("reduced_model_bench", s, next());
    else if (s == "--cache") a.cache = next();
    else if (s == "--no-dem") a.dem = false;
    else {
      std::fprintf(stderr, "unknown option %s\n", s.c_str());
      std::exit(2);
    }
  }
  return a;
}

dem::MechanismSetting Setting(const std::string& keyword, std::vector<double> values) {
  dem::MechanismSetting s{keyword, {}};
  for (const double v : values) s.parameters.push_back(dem::HumidityDependent::Constant(v));
  return s;
}

// One evaluation of the table with these mechanisms: from the model
// (ReducedChargingModel::SeriesAt) or, direct, a replay per Delta phi and
// record side by side; returns a checksum.
double TableEvaluation(const calibration::ReducedChargingModel& model, const calibration::ExperimentTable& table,
                       const std::map<calibration::BedCondition, double>& longest, const dem::BedConfig& config,
                       const dem::ChargeMechanisms& mechanisms, bool direct) {
  const auto humidities = table.RelativeHumidities();
  std::vector<double> phis;
  for (const double rh : humidities) phis.push_back(config.humidity_curve->Evaluate(rh));
  double checksum = 0.0;
  for (const auto& [condition, time] : longest) {
    const auto& records = model.records().at(condition);
    std::vector<calibration::ReplayedSeries> series =
        direct ? calibration::ReplayBatch(*records.front(), phis, mechanisms) : model.SeriesAt(condition, phis, mechanisms);
    for (std::size_t k = 1; direct && k < records.size(); ++k) {  // the mean over the realizations
      const auto more = calibration::ReplayBatch(*records[k], phis, mechanisms);
      for (std::size_t h = 0; h < phis.size(); ++h)
        for (std::size_t t = 0; t < more[h].q_per_m_uC_per_kg.size(); ++t)
          series[h].q_per_m_uC_per_kg[t] += (more[h].q_per_m_uC_per_kg[t] - series[h].q_per_m_uC_per_kg[t]) / (k + 1.0);
    }
    for (std::size_t h = 0; h < humidities.size(); ++h) {
      const calibration::ChargingResponse response = series[h].AsResponse();
      for (const auto& m : table.AtHumidity(humidities[h]))
        if (!(calibration::BedCondition::Of(m) < condition) && !(condition < calibration::BedCondition::Of(m)))
          checksum += response.At(m.time_s);
    }
  }
  return checksum;
}

double BreakdownEvaluation(const calibration::ReducedChargingModel& model, const calibration::ExperimentTable& table,
                           const std::map<calibration::BedCondition, double>& longest, const dem::BedConfig& config,
                           double field_V_per_m, bool direct) {
  const std::vector<dem::MechanismSetting> settings = {Setting("breakdown", {field_V_per_m})};
  return TableEvaluation(model, table, longest, config, dem::ChargeMechanisms(dem::MakeSubModels(settings, 50.0)), direct);
}

// A row of the table: the median time per evaluation and the coupled DEM's over it.
void PrintRow(const std::string& name, const std::vector<double>& times, double dem_total_s) {
  const double ms = 1e3 * Median(times);
  std::printf("| %s | %.2f | %s |\n", name.c_str(), ms,
              dem_total_s > 0 ? std::to_string(static_cast<long>(dem_total_s * 1e3 / ms)).c_str() : "-");
}

// The breakdown rows: a replay per Delta phi (what the table is made of);
// the table's first evaluation (its nodes made, on a fresh model each
// repeat); and later evaluations as a search makes them, at E_bd 1 % apart
// (a new node now and then).
void BreakdownRows(const calibration::ReducedChargingModel& model, const calibration::ExperimentTable& table,
                   const std::map<calibration::BedCondition, double>& longest, const dem::BedConfig& config,
                   double field_V_per_m, int repeats, double dem_total_s) {
  std::vector<double> direct, first, later;
  double checksum = 0.0;
  for (int r = 0; r < repeats; ++r) {
    auto t0 = Clock::now();
    checksum += BreakdownEvaluation(model, table, longest, config, field_V_per_m, true);
    direct.push_back(Seconds(t0, Clock::now()));
    const calibration::ReducedChargingModel fresh(model.records(), model.relaxation_records());
    t0 = Clock::now();
    checksum += BreakdownEvaluation(fresh, table, longest, config, field_V_per_m, false);
    first.push_back(Seconds(t0, Clock::now()));
  }
  checksum += BreakdownEvaluation(model, table, longest, config, field_V_per_m, false);  // the first, not timed
  for (int r = 1; r <= 4 * repeats; ++r) {
    const auto t0 = Clock::now();
    checksum += BreakdownEvaluation(model, table, longest, config, field_V_per_m * (1.0 + 0.01 * r), false);
    later.push_back(Seconds(t0, Clock::now()));
  }
  PrintRow("breakdown (replayed, a replay per Delta phi)", direct, dem_total_s);
  PrintRow("breakdown (table, first evaluation)", first, dem_total_s);
  PrintRow("breakdown (table, later evaluations, E_bd 1 % apart)", later, dem_total_s);
  std::printf("  (breakdown table, later evaluations: slowest %.2f ms of %zu)\n",
              1e3 * *std::max_element(later.begin(), later.end()), later.size());
  if (checksum == 0.0) std::printf("(checksum 0)\n");
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = Parse(argc, argv);
  const dem::BedConfig config = dem::ReadBedConfig(args.config);
  const calibration::DemBed bed = calibration::BedFromConfig(config, args.threads);
  const calibration::ExperimentTable table = calibration::ReadExperimentTable(args.table);
  std::map<calibration::BedCondition, double> longest;
  for (const auto& m : table.rows)
    longest[calibration::BedCondition::Of(m)] = std::max(longest[calibration::BedCondition::Of(m)], m.time_s);
  const calibration::RecordCache cache(args.cache);

  std::printf("reduced_model_bench: %zu readings, %zu humidities, %zu bed conditions; DEM on %d threads\n",
              table.rows.size(), table.RelativeHumidities().size(), longest.size(), args.threads);
  calibration::ReducedChargingModel::Records records, relaxation;
  double dem_total_s = 0.0;
  for (const auto& [condition, time] : longest) {
    const std::string key = "reduced_model_bench 3\n" + condition.Describe() + "\nthreads " +
                            std::to_string(args.threads) + "\n" + config.source_text;
    std::optional<dem::ChargeRecord> record = cache.Load(key), relaxed = cache.Load("relaxation\n" + key);
    double dem_s = -1.0, recording_s = -1.0;
    if (!record) {
      record.emplace();
      const auto t0 = Clock::now();
      calibration::SimulateChargeSeries(bed, condition, 1.0, time, std::nullopt, {}, &*record);
      recording_s = Seconds(t0, Clock::now());
      cache.Store(key, *record);
    }
    if (!relaxed) {  // the record of an initial charge's relaxation (the initial_charge row)
      relaxed.emplace();
      calibration::SimulateRelaxationRecord(bed, condition, time, {}, &*relaxed);
      cache.Store("relaxation\n" + key, *relaxed);
    }
    if (args.dem) {
      const auto t0 = Clock::now();
      calibration::SimulateChargeSeries(bed, condition, 1.0, time);
      dem_s = Seconds(t0, Clock::now());
      dem_total_s += dem_s;
    }
    std::printf("  %s: %zu spheres, %zu events in %zu commits, record %.1f MB; coupled DEM %.2f s%s\n",
                condition.Describe().c_str(), record->mass_kg.size(), record->events(), record->commits(),
                static_cast<double>(record->MemoryBytes()) / 1e6, dem_s,
                recording_s > 0 ? (", with recording " + std::to_string(recording_s) + " s").c_str() : "");
    records[condition].push_back(std::make_shared<const dem::ChargeRecord>(std::move(*record)));
    relaxation[condition].push_back(std::make_shared<const dem::ChargeRecord>(std::move(*relaxed)));
  }
  const calibration::ReducedChargingModel model(std::move(records), std::move(relaxation));

  const std::vector<std::pair<std::string, std::vector<dem::MechanismSetting>>> variants = {
      {"baseline (linear)", {}},
      {"baseline (replayed)", {}},
      {"leakage", {Setting("leakage", {100.0})}},
      {"wall_relaxation", {Setting("wall_relaxation", {100.0})}},
      {"breakdown", {Setting("breakdown", {5e5})}},
      {"initial_charge", {Setting("initial_charge", {-2.0, 0.3, 1.0})}},
      {"wall_adhesion", {Setting("wall_adhesion", {0.05})}},
      {"new_area_only", {Setting("new_area_only", {})}},
      {"rough_contact", {Setting("rough_contact", {1.25, 1e-6})}},
      {"wall_contamination", {Setting("wall_contamination", {0.3, 1e4})}},
  };
  std::printf("one evaluation of the table (every reading; a replay per humidity and condition), one core, median of %d:\n",
              args.repeats);
  std::printf("| model | ms per evaluation | coupled DEM of the same conditions / evaluation |\n|---|---|---|\n");
  for (const auto& [name, settings] : variants) {
    if (name == "breakdown") {
      BreakdownRows(model, table, longest, config, settings.front().parameters.front().At(50.0), args.repeats,
                    dem_total_s);
      continue;
    }
    const dem::ChargeMechanisms mechanisms(dem::MakeSubModels(settings, 50.0));
    std::vector<double> times;
    double checksum = 0.0;
    for (int r = 0; r < args.repeats; ++r) {
      const auto t0 = Clock::now();
      if (name == "baseline (linear)") {
        for (const double rh : table.RelativeHumidities()) {
          const double phi = config.humidity_curve->Evaluate(rh);
          for (const auto& m : table.AtHumidity(rh)) checksum += model.Predict(phi, m).q_per_m_uC_per_kg;
        }
      } else {
        checksum += TableEvaluation(model, table, longest, config, mechanisms, false);
      }
      times.push_back(Seconds(t0, Clock::now()));
    }
    PrintRow(name, times, dem_total_s);
    if (checksum == 0.0) std::printf("(checksum 0)\n");
  }
  if (dem_total_s > 0) std::printf("coupled DEM of the %zu conditions at 1 eV: %.2f s\n", longest.size(), dem_total_s);
  return 0;
}
