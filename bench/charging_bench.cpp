// Benchmark of tribocharging on vibrated-bed-4k (issue: "charging with
// fields adds at most 30 % to a mechanics step at 4k particles; the fast
// solver scales no worse than N log N").
//
// Part 1: one settled packing of the config, then rounds of four runs from it:
//   mechanics only | charging without field | charging (contact field) |
//   charging + electrostatic forces, each vibrated for --warmup steps, then
//   all timed over --steps steps in --blocks alternating blocks (block b of
//   every variant in turn, so that a burst of other load hits all alike).
//   Prints the time per step of each and its ratio to mechanics in the same
//   round, medians over rounds (a median over blocks would leave out the
//   few blocks that hold the field refreshes).
//   --field-solver picks the contact field's particle solver.
// Part 2: the field solvers on random beds of N = 1k, 4k, 16k, 64k charges at
//   the 4k bed's density, in a slab of fixed depth and in a cube: the field
//   at every charge by direct summation (O(N^2); at 64k only the error
//   sample), by Barnes-Hut (tree build + N evaluations) and by P3M (Build +
//   N evaluations on an instance that keeps its kernel), their RMS errors and
//   the growth of their cost per factor 4 in N against N log N's.
//
//   build/release/bench/charging_bench [--config data/configs/vibrated_bed_4k.toml]
//       [--rounds 3] [--warmup 2000] [--steps 5000] [--threads 1] [--skip-solver] [--skip-bed]
//       [--margin M (charging.near_field_margin_m)] [--field-interval N (charging.field_update_interval_steps)]
//       [--tolerance T (charging.field_refresh_tolerance)] [--charge-ratio R (charging.field_refresh_charge_ratio)]
//       [--only V (run only variant V = 0..3, for a profiler)] [--direct-field (the reference contact field)]
//       [--blocks B (timed blocks per round, default 10)]
//       [--field-solver barnes_hut|p3m (charging.field_solver: the particles' far field)]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "tribo/dem/contact_field.hpp"
#include "tribo/dem/field_solver.hpp"
#include "tribo/dem/p3m_field.hpp"
#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"
#include "tribo/dem/bed_config.hpp"
#include "bench_support.hpp"

namespace {

using namespace tribo;
using bench::Clock;
using bench::Median;
using bench::Seconds;

struct Args {
  std::string config = "data/configs/vibrated_bed_4k.toml";
  int rounds = 3;
  long warmup = 2000;
  long steps = 5000;
  int threads = 1;
  bool solver = true;
  bool bed = true;
  double margin_m = 0.0;     // 0: the config's charging.near_field_margin_m
  int field_interval = 0;    // 0: the config's charging.field_update_interval_steps
  double tolerance = -1.0;   // < 0: the config's charging.field_refresh_tolerance
  double charge_ratio = 0.0; // 0: the config's charging.field_refresh_charge_ratio
  int only = -1;             // >= 0: run only this variant (for profiling; no ratios)
  int blocks = 10;           // timed blocks per round, the variants alternating
  bool direct_field = false; // the contact field by direct summation (charging.direct_contact_field), for q/m checks
  bool p3m = false;          // the particles' far field by P3M (charging.field_solver = "p3m")
};

Args Parse(int argc, char** argv) {
  Args a;
  for (int k = 1; k < argc; ++k) {
    const std::string s = argv[k];
    auto next = [&]() -> std::string {
      if (k + 1 >= argc) {
        std::fprintf(stderr, "charging_bench: %s needs a value\n", s.c_str());
        std::exit(2);
      }
      return argv[++k];
    };
    if (s == "--config") a.config = next();
    else if (s == "--rounds") a.rounds = bench::ParseNumber<int>("charging_bench", s, next());
    else if (s == "--warmup") a.warmup = bench::ParseNumber<long>("charging_bench", s, next());
    else if (s == "--steps") a.steps = bench::ParseNumber<long>("charging_bench", s, next());
    else if (s == "--threads") a.threads = bench::ParseNumber<int>("charging_bench", s, next());
    else if (s == "--skip-solver") a.solver = false;
    else if (s == "--margin") a.margin_m = bench::ParseNumber<double>("charging_bench", s, next());
    else if (s == "--field-interval") a.field_interval = bench::ParseNumber<int>("charging_bench", s, next());
    else if (s == "--tolerance") a.tolerance = bench::ParseNumber<double>("charging_bench", s, next());
    else if (s == "--charge-ratio") a.charge_ratio = bench::ParseNumber<double>("charging_bench", s, next());
    else if (s == "--only") a.only = bench::ParseNumber<int>("charging_bench", s, next());
    else if (s == "--blocks") a.blocks = bench::ParseNumber<int>("charging_bench", s, next());
    else if (s == "--direct-field") a.direct_field = true;
    else if (s == "--field-solver") {
      const std::string v = next();
      if (v != "barnes_hut" && v != "p3m") {
        std::fprintf(stderr, "charging_bench: --field-solver must be barnes_hut or p3m; got %s\n", v.c_str());
        std::exit(2);
      }
      a.p3m = v == "p3m";
    }
    else if (s == "--skip-bed") a.bed = false;
    else {
      std::fprintf(stderr, "charging_bench: unknown argument %s\n", s.c_str());
      std::exit(2);
    }
  }
  if (a.only < -1 || a.only > 3) {
    std::fprintf(stderr, "charging_bench: --only takes a variant index in [0, 3]; got %d\n", a.only);
    std::exit(2);
  }
  if (a.blocks < 1 || a.steps < a.blocks) {
    std::fprintf(stderr, "charging_bench: --blocks must be in [1, --steps]; got %d\n", a.blocks);
    std::exit(2);
  }
  return a;
}

struct Variant {
  const char* name;
  bool charging;
  bool field;   // field feedback at contacts (other particles, wall charge)
  bool forces;
};

// The cost of one contact-field refresh (each part alone and both) on the
// bed as the charging variant left it: minimum and median of 7 repeats (the
// minimum is the least disturbed by other work on the machine).
void TimeRefresh(const dem::SimulationOptions& o, const dem::Simulation& sim, int threads) {
  if (sim.wall_charge() == nullptr) return;
  dem::ContactFieldOptions field_options;
  field_options.near_margin_m = o.charging.near_field_margin_m;
  field_options.particle_solver = o.charging.field_solver;
  field_options.centre_fields = o.charging.electrostatic_forces;  // as the simulation sets it
  dem::ContactField field(o.container, field_options);
  const dem::ParticleArrays& p = sim.particles();
  field.Refresh(p, sim.wall_charge(), threads);
  const dem::ContactFieldParts parts[] = {{true, false}, {false, true}, {true, true}};
  const char* names[] = {"particle part", "wall part", "both"};
  std::printf("# one contact-field refresh at the end of the charging window, ms (min / median of 7):");
  for (int k = 0; k < 3; ++k) {
    std::vector<double> t;
    for (int r = 0; r < 7; ++r) {
      const auto start = Clock::now();
      field.Refresh(p, sim.wall_charge(), threads, parts[k]);
      t.push_back(Seconds(start, Clock::now()));
    }
    std::printf("  %s %.2f / %.2f", names[k], 1e3 * *std::min_element(t.begin(), t.end()), 1e3 * Median(t));
  }
  std::printf("\n");
}

void BedBenchmark(const Args& args) {
  const dem::BedConfig config = dem::ReadBedConfig(args.config);
  dem::SimulationOptions base = config.simulation;
  base.num_threads = args.threads;
  if (args.margin_m > 0.0) base.charging.near_field_margin_m = args.margin_m;
  if (args.field_interval > 0) base.charging.field_update_interval_steps = args.field_interval;
  if (args.tolerance >= 0.0) base.charging.field_refresh_tolerance = args.tolerance;
  if (args.charge_ratio > 0.0) base.charging.field_refresh_charge_ratio = args.charge_ratio;
  base.charging.direct_contact_field = args.direct_field;
  if (args.p3m) base.charging.field_solver = dem::ParticleFieldSolver::kP3M;
  dem::ParticleArrays particles = dem::InsertRandomPacking(config.insertion, base.container,
                                                           base.particle_material.density_kg_per_m3);
  const double dt = base.time_step_s;
  {
    dem::SimulationOptions settle = base;
    settle.charging.enabled = false;
    dem::Simulation sim(settle, particles);
    sim.Run(static_cast<std::int64_t>(std::llround(config.settle_time_s / dt)));
    particles = sim.particles();
  }
  const std::size_t n = particles.size();
  std::printf("# vibrated bed: %s, %zu particles, %d thread(s), warm-up %ld + timed %ld steps, %d rounds, "
              "particle field by %s\n",
              args.config.c_str(), n, args.threads, args.warmup, args.steps, args.rounds,
              args.p3m ? "P3M" : "Barnes-Hut");
  std::printf("# near_field_margin_m %g, field_update_interval_steps %d, charge_update_interval_steps %d, "
              "field_refresh_charge_ratio %g, field_refresh_tolerance %g\n",
              base.charging.near_field_margin_m, base.charging.field_update_interval_steps,
              base.charging.charge_update_interval_steps, base.charging.field_refresh_charge_ratio,
              base.charging.field_refresh_tolerance);
  const Variant variants[] = {{"mechanics", false, false, false},
                              {"charging, no field", true, false, false},
                              {"charging", true, true, false},
                              {"charging+forces", true, true, true}};
  constexpr int kVariants = 4;
  std::vector<double> per_step[kVariants], ratio[kVariants];
  double events_per_step[kVariants] = {};
  double q_per_m[kVariants] = {};
  double refreshes[kVariants] = {};
  dem::Simulation::FieldRefreshCounts why[kVariants] = {};
  for (int round = 0; round < args.rounds; ++round) {
    // All variants from the same packing, warmed up, then timed in
    // alternating blocks (each block of every variant in turn), so that a
    // burst of other load on the machine hits all of them alike.
    std::vector<std::unique_ptr<dem::Simulation>> sims(kVariants);
    dem::SimulationOptions options[kVariants];
    std::int64_t transfers_before[kVariants] = {}, refreshes_before[kVariants] = {};
    dem::Simulation::FieldRefreshCounts why_before[kVariants] = {};
    for (int v = 0; v < kVariants; ++v) {
      if (args.only >= 0 && v != args.only) continue;
      dem::SimulationOptions& o = options[v];
      o = base;
      o.charging.enabled = variants[v].charging;
      o.charging.electrostatic_forces = variants[v].forces;
      o.charging.particle_field = o.charging.wall_charge_field = variants[v].field;
      if (variants[v].charging && o.charging.acceleration < 100.0) o.charging.acceleration = 100.0;
      sims[v] = std::make_unique<dem::Simulation>(o, particles);
      sims[v]->SetVibration(true);
      sims[v]->Run(args.warmup);
      transfers_before[v] = sims[v]->Diagnostics().charge_transfers;
      refreshes_before[v] = sims[v]->field_refreshes();
      why_before[v] = sims[v]->field_refresh_counts();
    }
    double t_round[kVariants] = {};
    for (int b = 0; b < args.blocks; ++b) {
      const long block = args.steps / args.blocks + (b < args.steps % args.blocks ? 1 : 0);
      double t_block[kVariants] = {};
      for (int v = 0; v < kVariants; ++v) {
        if (!sims[v]) continue;
        const auto start = Clock::now();
        sims[v]->Run(block);
        t_block[v] = Seconds(start, Clock::now());
        t_round[v] += t_block[v];
      }
    }
    for (int v = 0; v < kVariants; ++v) {
      if (!sims[v]) {
        t_round[v] = NAN;
        continue;
      }
      dem::Simulation& sim = *sims[v];
      const dem::BedDiagnostics d = sim.Diagnostics();
      t_round[v] /= static_cast<double>(args.steps);
      events_per_step[v] = static_cast<double>(d.charge_transfers - transfers_before[v]) / static_cast<double>(args.steps);
      q_per_m[v] = d.charge_per_mass_uC_per_kg;
      refreshes[v] = static_cast<double>(sim.field_refreshes() - refreshes_before[v]);
      const auto& c = sim.field_refresh_counts();
      why[v] = {c.interval - why_before[v].interval, c.particle_motion - why_before[v].particle_motion,
                c.wall_motion - why_before[v].wall_motion, c.particle_charge - why_before[v].particle_charge,
                c.wall_charge - why_before[v].wall_charge};
      per_step[v].push_back(t_round[v]);
      if (v == 2 && round + 1 == args.rounds) TimeRefresh(options[v], sim, args.threads);
    }
    if (args.only < 0)
      for (int v = 0; v < kVariants; ++v) ratio[v].push_back(t_round[v] / t_round[0]);
    std::printf("round %d:", round + 1);
    for (int v = 0; v < kVariants; ++v) std::printf("  %s %.1f us/step (x%.3f)", variants[v].name, 1e6 * t_round[v], t_round[v] / t_round[0]);
    std::printf("\n");
  }
  std::printf("\n%-18s %10s %16s %18s %18s %16s %12s\n", "variant", "us/step", "particle-steps/s",
              "ratio to mechanics", "charge events/step", "field refreshes", "q/m uC/kg");
  for (int v = 0; v < kVariants; ++v) {
    if (args.only >= 0 && v != args.only) continue;
    const double t = Median(per_step[v]);
    std::printf("%-20s %10.1f %16.3e %18.3f %18.1f %16.0f %12.4g\n", variants[v].name, 1e6 * t,
                static_cast<double>(n) / t, Median(ratio[v]), events_per_step[v], refreshes[v], q_per_m[v]);
  }
  std::printf("(medians over %d rounds of the time per step and of the round's ratio to mechanics; each round\n"
              " timed in %d alternating blocks. Not a median over blocks: the refreshes fall in a few blocks)\n",
              args.rounds, args.blocks);
  std::printf("refreshes of the last round by cause: interval / particle motion / wall motion / particle charge / wall charge\n");
  for (int v = 0; v < kVariants; ++v)
    std::printf("  %-20s %lld / %lld / %lld / %lld / %lld\n", variants[v].name, static_cast<long long>(why[v].interval),
                static_cast<long long>(why[v].particle_motion), static_cast<long long>(why[v].wall_motion),
                static_cast<long long>(why[v].particle_charge), static_cast<long long>(why[v].wall_charge));
  std::printf("\n");
}

// The two shapes of the solver benchmark, both at the 4k bed's density:
// the bed's own way of growing (a slab of fixed depth, 30 mm wide at N = 4k,
// 10 mm deep, so a flat sheet at large N) and a cube of growing edge (the
// same shape at every N, so only N changes).
enum class SolverShape { kSlab, kCube };

void SolverBenchmark(SolverShape shape, int threads) {
  const bool slab = shape == SolverShape::kSlab;
  std::printf("# field solver: field at every one of N random charges (%s, mostly negative), %d thread(s)\n",
              slab ? "bed-like slab 10 mm deep" : "cube at the bed's density", threads);
  std::printf("#   Barnes-Hut: tree build + N fields, a new tree each time; P3M: spreading, FFT convolution,\n"
              "#   pair sums + N fields on one instance, which keeps its kernel's transform (a function of the\n"
              "#   mesh only) from its first Build ('P3M 1st build s': that Build alone, kernel included);\n"
              "#   times are medians of 5 alternating repeats\n");
  std::printf("%8s %12s %12s %12s %12s %10s %10s %10s %10s\n", "N", "direct s", "BH s", "P3M s", "1st build s",
              "BH error", "P3M error", "BH growth", "P3M growth");
  std::mt19937_64 rng(7);
  auto uniform = [&]() { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
  double previous_bh = 0.0, previous_p3m = 0.0, previous_n = 0.0;
  for (const int n : {1000, 4000, 16000, 64000}) {
    // Same density as the 4k bed: 4000 charges in 30 x 30 x 10 mm.
    const double width = slab ? 0.03 * std::sqrt(n / 4000.0) : std::cbrt(n * (0.03 * 0.03 * 0.01 / 4000.0));
    const double depth = slab ? 0.01 : width;
    std::vector<tribo::dem::Vec3> x(n);
    std::vector<double> q(n);
    for (int k = 0; k < n; ++k) {
      x[k] = tribo::dem::Vec3(width * (uniform() - 0.5), width * (uniform() - 0.5), depth * uniform());
      q[k] = -1e-11 * (0.2 + uniform()) + (k % 7 == 0 ? 1.5e-11 : 0.0);
    }
    std::vector<tribo::dem::Vec3> direct(n), fast(n), mesh(n);
    // Direct summation: repeat small N to get a measurable time; at 64k only
    // every 16th target (the error sample), its time not reported.
    const bool full_direct = n <= 16000;
    const int repeats_direct = n <= 1000 ? 5 : 1;
    auto t0 = Clock::now();
    for (int r = 0; r < repeats_direct; ++r)
      for (int k = 0; k < n; k += full_direct ? 1 : 16)
        direct[k] = tribo::dem::DirectField_V_per_m(x, q, x[k], static_cast<std::size_t>(k));
    auto t1 = Clock::now();
    const double t_direct = full_direct ? Seconds(t0, t1) / repeats_direct : NAN;
    tribo::dem::P3MField p3m(tribo::dem::P3MField::Options{});
    t0 = Clock::now();
    p3m.Build(x, q, {}, threads);  // the first Build transforms the kernel
    t1 = Clock::now();
    const double t_first = Seconds(t0, t1);
    std::vector<double> t_bh, t_p3m;
    for (int r = 0; r < 5; ++r) {
      t0 = Clock::now();
      tribo::dem::BarnesHutField tree(tribo::dem::BarnesHutField::Options{});
      tree.Build(x, q);
      tree.FieldsAt(x, fast, {}, true, nullptr, threads);
      t1 = Clock::now();
      t_bh.push_back(Seconds(t0, t1));
      t0 = Clock::now();
      p3m.Build(x, q, {}, threads);
      p3m.FieldsAt(x, mesh, {}, true, threads);
      t1 = Clock::now();
      t_p3m.push_back(Seconds(t0, t1));
    }
    const double bh = Median(t_bh), pm = Median(t_p3m);
    double e2 = 0, m2 = 0, r2 = 0;
    for (int k = 0; k < n; k += full_direct ? 1 : 16) {
      e2 += (fast[k] - direct[k]).squaredNorm();
      m2 += (mesh[k] - direct[k]).squaredNorm();
      r2 += direct[k].squaredNorm();
    }
    std::printf("%8d %12.4e %12.4e %12.4e %12.4e %10.2e %10.2e", n, t_direct, bh, pm, t_first, std::sqrt(e2 / r2),
                std::sqrt(m2 / r2));
    if (previous_n > 0) {
      const double nlogn = n * std::log2(static_cast<double>(n)) / (previous_n * std::log2(previous_n));
      std::printf(" %10.2f %10.2f   (N x%.0f, N log N x%.2f)", bh / previous_bh, pm / previous_p3m, n / previous_n,
                  nlogn);
    }
    std::printf("\n");
    previous_bh = bh;
    previous_p3m = pm;
    previous_n = n;
  }
  const auto mesh = tribo::dem::P3MField::Options{};
  std::printf("#   P3M options: order %d, sigma %.2f h, cutoff %.2f sigma, h %.2f mean spacings\n\n", mesh.order,
              mesh.sigma_in_spacings, mesh.cutoff_in_sigmas, mesh.spacing_per_charge);
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = Parse(argc, argv);
  try {
    if (args.bed) BedBenchmark(args);
    if (args.solver) {
      SolverBenchmark(SolverShape::kSlab, args.threads);
      SolverBenchmark(SolverShape::kCube, args.threads);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "charging_bench: %s\n", e.what());
    return 2;
  }
  return 0;
}
