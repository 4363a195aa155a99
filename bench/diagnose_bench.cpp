// Benchmark of `tribocal diagnose` (issue 15: "the time of one diagnosis on
// 2 cores, once the DEM records exist (target: under 2 minutes for a table
// the size of the bundled one, all 7 mechanisms tried), and from scratch").
//
// 1. From scratch: RunDiagnose with an empty cache folder, so the bed
//    records are simulated (the coupled DEM at 1 eV, recording), then every
//    candidate fitted. No fidelity check (it is a coupled DEM run per
//    humidity and mass loading, timed apart in docs/benchmarks.md).
// 2. With the records: the same diagnosis again on that cache, --repeats
//    times; the median.
// Both print the wall time and the verdict, and the ratio of the two. With
// --cache DIR the first run uses (and fills) that cache instead of an empty
// one, so that the cached diagnosis can be timed again without simulating.
// The bed's mechanics are candidates as in the CLI (--bed-mechanics,
// default all): from scratch includes their grid runs (issue 28: "target
// <= 15 min with every mechanics candidate; with the records cached <= 2 min").
//
//   build/release/bench/diagnose_bench [--table data/tables/default_experiment.csv]
//       [--config data/configs/calibration_bed.toml] [--threads 2] [--repeats 3] [--bed-mechanics all|none|a,b]
//       [--cache DIR]
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <unistd.h>
#include <vector>

#include "bench_support.hpp"
#include "tribocal/diagnose_command.hpp"

int main(int argc, char** argv) {
  using namespace tribo;
  namespace fs = std::filesystem;
  std::string table = "data/tables/default_experiment.csv", config = "data/configs/calibration_bed.toml";
  int threads = 2, repeats = 3;
  std::string cache;
  std::vector<std::string> mechanics = {"all"};
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    auto value = [&]() -> std::string {
      if (k + 1 >= argc) {
        std::fprintf(stderr, "diagnose_bench: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++k];
    };
    if (a == "--table") table = value();
    else if (a == "--config") config = value();
    else if (a == "--threads") threads = bench::ParseNumber<int>(argv[0], a, value());
    else if (a == "--repeats") repeats = bench::ParseNumber<int>(argv[0], a, value());
    else if (a == "--cache") cache = value();
    else if (a == "--bed-mechanics") {
      mechanics.clear();
      const std::string list = value();
      for (std::size_t at = 0; at <= list.size();) {
        const std::size_t comma = std::min(list.find(',', at), list.size());
        mechanics.push_back(list.substr(at, comma - at));
        at = comma + 1;
      }
    }
    else {
      std::fprintf(stderr, "diagnose_bench: unknown option %s\n", a.c_str());
      return 2;
    }
  }
  const fs::path work = fs::temp_directory_path() / ("tribocal_diagnose_bench_" + std::to_string(::getpid()));
  fs::remove_all(work);
  app::DiagnoseRequest request;
  request.calibration.table_path = table;
  request.calibration.config_path = config;
  request.output_directory = (work / "out").string();
  request.cache_directory = cache.empty() ? (work / "cache").string() : cache;
  request.calibration.threads = threads;
  request.progress = false;
  request.plot = false;
  request.fidelity = false;
  request.bed_mechanics = mechanics;
  std::printf("diagnose_bench: %s with %s, %d threads\n", table.c_str(), config.c_str(), threads);
  auto t0 = bench::Clock::now();
  app::DiagnoseReport r = app::RunDiagnose(request);
  const double scratch = bench::Seconds(t0, bench::Clock::now());
  std::printf("%s (%d bed records and %d bed-mechanics grid runs simulated, %d and %d from the cache): %.1f s; %s\n",
              cache.empty() ? "from scratch" : "first run on the cache", r.simulated, r.mechanics_simulated, r.from_cache,
              r.mechanics_from_cache, scratch, r.headline.c_str());
  std::vector<double> times;
  for (int k = 0; k < repeats; ++k) {
    t0 = bench::Clock::now();
    r = app::RunDiagnose(request);
    times.push_back(bench::Seconds(t0, bench::Clock::now()));
    std::printf("with the records (%d, and %d grid runs, from the cache), run %d: %.1f s; %d candidates\n", r.from_cache,
                r.mechanics_from_cache, k + 1, times.back(), r.candidates);
  }
  const double median = bench::Median(times);
  std::printf("median with the records: %.1f s (targets: 10 s without the bed's mechanics, issue 27; 120 s with them, "
              "issue 28)",
              median);
  if (cache.empty()) std::printf("; from scratch / with records: %.2f", scratch / median);
  std::printf("\n");
  fs::remove_all(work);
  return 0;
}
