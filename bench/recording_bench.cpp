// What a charge record costs (issue 28: "recording costs 2.4x a plain run at
// 1 g; bring it to <= 1.3x"): the coupled DEM of one bed condition at 1 eV,
// a plain run and a run writing its charge record, alternated --rounds times
// in one process so that both see the same machine; prints each run's wall
// time, the medians and their ratio, and the record's size.
//
//   build/release/bench/recording_bench [--config data/configs/calibration_bed.toml]
//       [--mass 1] [--time 50] [--threads 2] [--rounds 3]
// --time is the experiment time (s) the runs cover, as a table's longest reading.
#include <cstdio>
#include <string>
#include <vector>

#include "bench_support.hpp"
#include "tribo/calibration/dem_response.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/dem/charge_record.hpp"

namespace {

using namespace tribo;
using bench::Clock;
using bench::Median;
using bench::Seconds;

struct Args {
  std::string config = "data/configs/calibration_bed.toml";
  double mass_g = 1.0;
  double time_s = 50.0;
  int threads = 2;
  int rounds = 3;
};

Args Parse(int argc, char** argv) {
  Args a;
  for (int k = 1; k < argc; ++k) {
    const std::string s = argv[k];
    auto next = [&]() -> std::string {
      if (k + 1 >= argc) {
        std::fprintf(stderr, "recording_bench: %s needs a value\n", s.c_str());
        std::exit(2);
      }
      return argv[++k];
    };
    if (s == "--config") a.config = next();
    else if (s == "--mass") a.mass_g = bench::ParseNumber<double>("recording_bench", s, next());
    else if (s == "--time") a.time_s = bench::ParseNumber<double>("recording_bench", s, next());
    else if (s == "--threads") a.threads = bench::ParseNumber<int>("recording_bench", s, next());
    else if (s == "--rounds") a.rounds = bench::ParseNumber<int>("recording_bench", s, next());
    else {
      std::fprintf(stderr, "recording_bench: unknown option %s\n", s.c_str());
      std::exit(2);
    }
  }
  if (a.mass_g <= 0.0 || a.time_s <= 0.0 || a.threads < 1 || a.rounds < 1) {
    std::fprintf(stderr, "recording_bench: --mass and --time must be > 0, --threads and --rounds >= 1\n");
    std::exit(2);
  }
  return a;
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = Parse(argc, argv);
  const dem::BedConfig config = dem::ReadBedConfig(args.config);
  const calibration::DemBed bed = calibration::BedFromConfig(config, args.threads);
  const calibration::BedCondition condition{args.mass_g, 0.0, 0.0};
  std::printf("recording_bench: %s, %g g, %g s of experiment time, %d threads, %d rounds\n", args.config.c_str(),
              args.mass_g, args.time_s, args.threads, args.rounds);
  std::vector<double> plain, recording;
  std::size_t events = 0, bytes = 0;
  for (int round = 0; round < args.rounds; ++round) {
    auto t0 = Clock::now();
    calibration::SimulateChargeSeries(bed, condition, 1.0, args.time_s);
    plain.push_back(Seconds(t0, Clock::now()));
    dem::ChargeRecord record;
    t0 = Clock::now();
    calibration::SimulateChargeSeries(bed, condition, 1.0, args.time_s, std::nullopt, {}, &record);
    recording.push_back(Seconds(t0, Clock::now()));
    events = record.events();
    bytes = record.MemoryBytes();
    std::printf("  round %d: plain %.2f s, recording %.2f s (ratio %.3f)\n", round + 1, plain.back(), recording.back(),
                recording.back() / plain.back());
  }
  const double p = Median(plain), r = Median(recording);
  std::printf("median: plain %.2f s, recording %.2f s, ratio %.3f; the record holds %zu events, %.1f MB\n", p, r,
              r / p, events, static_cast<double>(bytes) / 1e6);
  return 0;
}
