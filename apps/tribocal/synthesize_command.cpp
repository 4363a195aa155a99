// `tribocal synthesize`: the request checked, calibration::SynthesizeTable run
// (its runs kept in a folder of finished runs), and the table and answer key written.
#include "synthesize_command.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "output_folder.hpp"
#include "progress.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/calibration/calibration_inputs.hpp"
#include "tribo/calibration/forward_runs.hpp"
#include "tribo/calibration/run_group.hpp"
#include "tribo/calibration/text.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::app {
namespace fs = std::filesystem;
namespace {

std::string Text(double value) { return calibration::RoundTripText(value); }

std::string List(const std::vector<double>& values) {
  std::string out;
  for (std::size_t k = 0; k < values.size(); ++k) {
    if (k) out += ',';
    out += Text(values[k]);
  }
  return out;
}

void CheckWritable(const std::string& path, const char* what) {
  const fs::path p(path);
  const fs::path dir = p.has_parent_path() ? p.parent_path() : fs::path(".");
  std::error_code ec;
  fs::create_directories(dir, ec);
  const fs::path probe = fs::path(path + ".probe");
  std::ofstream out(probe);
  if (ec || !out) throw InputError(std::string(what) + " '" + path + "' cannot be written");
  out.close();
  fs::remove(probe, ec);
}

// Everything checked before the first run (on every rank, so that an error
// all meet is told once); the files only on the rank that writes them.
void CheckRequest(const dem::BedConfig& config, const SynthesizeRequest& request, bool writer) {
  if (!config.humidity_curve)
    throw ConfigError(config.Where("charging.humidity_curve") +
                      ": synthesize needs [charging.humidity_curve] (with charging.relative_humidity_percent): "
                      "the true Delta phi(RH) of the table");
  if (config.insertion_method != "random")
    throw ConfigError(config.Where("insertion.method") + ": insertion.method must be \"random\" for synthesize");
  const auto& o = request.table;
  if (const std::string m = o.Validate(); !m.empty()) throw ConfigError("synthesize: " + m);
  for (const double rh : o.rh_percent)
    if (!config.humidity_curve->Covers(rh))
      throw ConfigError(config.Where("charging.humidity_curve") + ": --rh " + Text(rh) +
                        " is outside the true curve's range [" + Text(config.humidity_curve->min_rh_percent()) + ", " +
                        Text(config.humidity_curve->max_rh_percent()) + "] %");
  const calibration::DemBed bed = calibration::BedFromConfig(config, request.threads);
  const double longest = *std::max_element(o.time_s.begin(), o.time_s.end());
  for (const double rh : o.rh_percent)
    for (const double m : o.mass_loading_g)
      calibration::CheckResponseRun(bed, calibration::BedCondition{m, 0.0, 0.0}, longest, rh);
  if (request.answer_key_path.empty())
    throw ConfigError("synthesize: --answer-key must name a file apart from the table");
  std::error_code ec;
  if (fs::weakly_canonical(request.answer_key_path, ec) == fs::weakly_canonical(request.table_path, ec))
    throw ConfigError("synthesize: --answer-key and --output name the same file (" + request.table_path + ")");
  if (writer) {
    CheckWritable(request.table_path, "--output");
    CheckWritable(request.answer_key_path, "--answer-key");
  }
}

}  // namespace

namespace {
std::string RunsDirectory(const SynthesizeRequest& request) {
  if (request.cache_directory) return *request.cache_directory;
  const fs::path table(request.table_path);
  std::string name = ".";  // built in steps: GCC 12 misreports "." + s + ".runs" (-Wrestrict)
  name += table.filename().string();
  name += ".runs";
  return (table.parent_path() / name).string();
}
}  // namespace

SynthesizeReport RunSynthesize(const SynthesizeRequest& request) {
  const calibration::RunGroup group = calibration::RunGroup::World();
  std::exception_ptr error;
  std::optional<dem::BedConfig> read;
  try {
    read.emplace(dem::ReadBedConfig(request.config_path));
    CheckRequest(*read, request, group.is_root());
    calibration::ProbeWritableFolder(RunsDirectory(request), "the folder of finished runs", group.rank());
  } catch (...) {
    error = std::current_exception();
  }
  group.Check(error);
  const dem::BedConfig& config = *read;

  const calibration::DemBed bed = calibration::BedFromConfig(config, request.threads);
  const calibration::ResponseCache cache(RunsDirectory(request), "q_per_m_uC_per_kg");
  const calibration::SyntheticRunCache runs{
      &cache, calibration::RunKey("tribocal synthesize run 1", TRIBOCAL_BUILD_ID, bed.simulation.num_threads, "",
                                  config.source_text)};
  SynthesizeReport report;
  report.runs = static_cast<int>(request.table.rh_percent.size() * request.table.mass_loading_g.size());
  std::unique_ptr<ProgressBar> bar;
  int current = 0;
  const auto made = calibration::SynthesizeTable(
      bed, *config.humidity_curve, request.table, group,
      [&](int run, int runs, std::int64_t done, std::int64_t total) {
        if (run != current) {
          if (bar) bar->Finish();
          current = run;
          bar = std::make_unique<ProgressBar>("synthesize: run " + std::to_string(run) + "/" + std::to_string(runs),
                                              1.0, request.progress);
        }
        bar->Update(static_cast<double>(done) / static_cast<double>(total));
      },
      runs, &report.from_cache);
  if (bar) bar->Finish();

  if (!group.is_root()) {  // rank 0 writes the files
    report.wrote_files = false;
    return report;
  }
  calibration::ExperimentTable table = made.table;
  const auto& o = request.table;
  table.comments = {
      "Synthetic: made by the full simulator, not measured.",
      "tribocal synthesize --config " + request.config_path + " --rh " + List(o.rh_percent) + " --mass " +
          List(o.mass_loading_g) + " --time " + List(o.time_s) + " --noise " + Text(o.relative_noise) +
          " --noise-floor " + Text(o.noise_floor_uC_per_kg) + " --seed " + std::to_string(o.seed) +
          " --threads " + std::to_string(bed.simulation.num_threads),
      "One coupled DEM run per (rh_percent, mass_loading_g) at the Delta phi of the config's "
      "[charging.humidity_curve] there; q/m read at each time_s (experiment time), plus Gaussian noise of "
      "sigma = max(noise |q/m|, noise floor) (std::normal_distribution of libstdc++, mt19937_64).",
      "The true Delta phi is in a separate answer key; only tests read it. The runs' trajectories depend on "
      "the thread count (the order of the force sums); a fit with the same --threads simulates the same beds."};
  nlohmann::json key = {{"made_by", table.comments[1]},
                        {"config", request.config_path},
                        {"rh_percent", made.true_rh_percent},
                        {"work_function_difference_eV", made.true_work_function_difference_eV}};
  WriteFileWhole(request.answer_key_path, key.dump(2) + "\n");
  WriteFileWhole(request.table_path, calibration::FormatExperimentTable(table));
  std::error_code ec;
  if (!request.cache_directory) fs::remove_all(RunsDirectory(request), ec);  // its work is done
  return report;
}

}  // namespace tribo::app
