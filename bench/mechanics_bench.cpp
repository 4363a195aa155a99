// Mechanics cost per particle-step as the bed grows (issue: "cost per
// particle-step must stay flat as N grows"), measured in one process.
//
// For N = 4k, 16k, 64k (the vibrated-bed-4k config, container radius scaled
// by sqrt(N/4000) so the bed keeps its depth and density): random insertion,
// settling, --warmup vibrated steps, then --blocks timed blocks of --steps
// steps each. With --ab 0|1 it runs two copies of each bed side by side, A
// with pipelined_step at its default and B with pipelined_step = 0|1 (both
// at every N and thread count: pipelined_step_min_particles = 0,
// pipelined_step_max_threads = --threads),
// alternating block by block (the same trajectory up to rounding, so the
// blocks compare like with like on a noisy machine).
//
//   build/release/bench/mechanics_bench [--config data/configs/vibrated_bed_4k.toml]
//       [--sizes 4000,16000,64000] [--threads 1] [--warmup 5000] [--steps 1000] [--blocks 10] [--ab 0|1]
//       [--state-dir DIR]
// --state-dir keeps each settled, warmed-up bed as a checkpoint in DIR and
// later runs restore it instead of settling again (the 64k settling takes
// minutes; under valgrind it would take hours).
// Prints per N: ns per particle-step (min / median of the blocks), neighbour
// builds, the growth against the smallest N, and with --ab the ratio of the
// two variants block by block (median).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"
#include "tribo/dem/state_archive.hpp"
#include "tribo/dem/bed_config.hpp"
#include "bench_support.hpp"

namespace {

using namespace tribo;
using bench::Clock;
using bench::Median;

struct Args {
  std::string config = "data/configs/vibrated_bed_4k.toml";
  std::vector<long> sizes = {4000, 16000, 64000};
  int threads = 1;
  long warmup = 5000;
  long steps = 1000;
  int blocks = 10;
  int ab = -1;  // 0 or 1: a second variant with pipelined_step = ab
  std::string state_dir;  // keep / reuse the warmed-up beds here (empty: never)
};

[[noreturn]] void Usage(const std::string& why) {
  std::fprintf(stderr, "mechanics_bench: %s\n", why.c_str());
  std::exit(2);
}

Args Parse(int argc, char** argv) {
  Args a;
  for (int k = 1; k < argc; ++k) {
    const std::string s = argv[k];
    auto next = [&]() -> std::string {
      if (k + 1 >= argc) Usage(s + " needs a value");
      return argv[++k];
    };
    if (s == "--config") a.config = next();
    else if (s == "--sizes") {
      a.sizes.clear();
      std::stringstream list(next());
      for (std::string item; std::getline(list, item, ',');) a.sizes.push_back(bench::ParseNumber<long>("mechanics_bench", "--sizes", item));
    } else if (s == "--threads") a.threads = bench::ParseNumber<int>("mechanics_bench", s, next());
    else if (s == "--warmup") a.warmup = bench::ParseNumber<long>("mechanics_bench", s, next());
    else if (s == "--steps") a.steps = bench::ParseNumber<long>("mechanics_bench", s, next());
    else if (s == "--blocks") a.blocks = bench::ParseNumber<int>("mechanics_bench", s, next());
    else if (s == "--state-dir") a.state_dir = next();
    else if (s == "--ab") a.ab = bench::ParseNumber<int>("mechanics_bench", s, next());
    else Usage("unknown argument " + s);
  }
  if (a.ab < -1 || a.ab > 1) Usage("--ab must be 0 or 1; got " + std::to_string(a.ab));
  if (a.sizes.empty() || a.steps < 1 || a.blocks < 1 || a.threads < 1) Usage("bad --sizes/--steps/--blocks/--threads");
  return a;
}

double TimeBlock(dem::Simulation& sim, long steps) {
  const auto start = Clock::now();
  sim.Run(steps);
  return std::chrono::duration<double>(Clock::now() - start).count();
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = Parse(argc, argv);
  try {
    const dem::BedConfig config = dem::ReadBedConfig(args.config);
    std::printf("# %s, %d thread(s), warm-up %ld vibrated steps, %d blocks of %ld steps\n", args.config.c_str(),
                args.threads, args.warmup, args.blocks, args.steps);
    std::printf("%8s %8s %14s %14s %8s %10s", "N", "R [mm]", "ns/p-step min", "ns/p-step med", "builds",
                "vs first");
    if (args.ab >= 0) std::printf(" %14s %12s", "B: ns med", "B/A median");
    std::printf("\n");
    double first_median = 0.0;
    for (const long n : args.sizes) {
      dem::SimulationOptions o = config.simulation;
      o.num_threads = args.threads;
      o.container.radius_m = config.simulation.container.radius_m * std::sqrt(static_cast<double>(n) / 4000.0);
      dem::InsertionOptions insertion = config.insertion;
      insertion.count = n;
      // --state-dir: the settled, warmed-up bed of an earlier run with the
      // same N, thread count and --warmup (written by the first such run).
      const std::string state_file =
          args.state_dir.empty() ? std::string()
                                 : args.state_dir + "/mechanics_bed_" + std::to_string(n) + "_t" +
                                       std::to_string(args.threads) + "_w" + std::to_string(args.warmup) + ".h5";
      std::optional<dem::StateArchive> saved;
      if (!state_file.empty() && std::filesystem::exists(state_file)) saved = dem::ReadStateArchive(state_file);
      dem::ParticleArrays particles;
      if (saved) {
        dem::StateLoader loader(*saved, "simulation/particles/");
        particles.VisitState(loader);  // the Simulation is then restored whole
      } else {
        particles = dem::InsertRandomPacking(insertion, o.container, o.particle_material.density_kg_per_m3);
      }
      // B (with --ab) goes through the same settling and warm-up: the two
      // follow the same trajectory up to rounding.
      dem::SimulationOptions ob = o;
      ob.pipelined_step = args.ab != 0;
      if (args.ab >= 0) {  // both paths at every N and thread count
        o.pipelined_step_min_particles = ob.pipelined_step_min_particles = 0;
        o.pipelined_step_max_threads = ob.pipelined_step_max_threads = args.threads;
      }
      std::vector<dem::Simulation> sims;
      sims.reserve(2);
      sims.emplace_back(o, particles);
      if (args.ab >= 0) sims.emplace_back(ob, particles);
      for (auto& sim : sims) {
        if (saved) {
          sim.RestoreState(*saved);
          continue;
        }
        sim.Run(static_cast<std::int64_t>(std::llround(config.settle_time_s / o.time_step_s)));
        sim.SetVibration(true);
        sim.Run(args.warmup);
      }
      if (!state_file.empty() && !saved) {
        dem::StateArchive archive;
        sims.front().SaveState(archive);
        dem::WriteStateArchive(state_file, archive, {{"note", "mechanics_bench bed after settling and warm-up"}});
      }
      dem::Simulation& a = sims.front();
      std::vector<double> ta, tb;
      const long builds_before = a.neighbor_list().builds();
      for (int k = 0; k < args.blocks; ++k) {
        ta.push_back(TimeBlock(a, args.steps));
        if (args.ab >= 0) tb.push_back(TimeBlock(sims.back(), args.steps));
      }
      const double scale = 1e9 * args.threads / (static_cast<double>(n) * static_cast<double>(args.steps));
      const double min_a = *std::min_element(ta.begin(), ta.end()) * scale, med_a = Median(ta) * scale;
      if (first_median == 0.0) first_median = med_a;
      std::printf("%8ld %8.1f %14.1f %14.1f %8ld %9.3fx", n, 1e3 * o.container.radius_m, min_a, med_a,
                  a.neighbor_list().builds() - builds_before, med_a / first_median);
      if (args.ab >= 0) {
        std::vector<double> r;
        for (std::size_t k = 0; k < ta.size(); ++k) r.push_back(tb[k] / ta[k]);
        std::printf(" %14.1f %11.3fx", Median(tb) * scale, Median(r));
      }
      std::printf("\n");
      std::fflush(stdout);
    }
    std::printf("(ns/p-step is core time: wall time x threads / particle-steps)\n");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mechanics_bench: %s\n", e.what());
    return 2;
  }
  return 0;
}
