// Reproducibility: the same inputs, seed and thread count give bit-identical
// particle states, through contacts, friction, rebuilds, sorting and vibration.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <random>
#include <vector>

#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"
#include "dem_test_support.hpp"

namespace tribo::dem {
namespace {

// Two spinning OpenMP threads on a busy 2-core machine can cost ~1 ms per
// parallel region, so the 2-thread runs are kept few and short.
constexpr long kSteps = 500;

struct State {
  std::vector<Vec3> x, v, w;
  std::vector<std::uint32_t> id;
  BedDiagnostics d;
  long builds = 0;
};

// ~300 spheres packed densely above the base, thrown at random (container
// frame), vibrated from the first step: hundreds of frictional impacts.
State RunBed(int threads, std::uint64_t seed) {
  SimulationOptions o;
  o.container = CylinderContainer{0.006, 0.012};
  o.vibration = Vibration{1.5e-3, 20.0};
  o.num_threads = threads;
  ParticleArrays p = test_support::ThrownBed(o.container, o.particle_material.density_kg_per_m3, seed);
  Simulation sim(o, std::move(p));
  sim.SetVibration(true);
  sim.Run(kSteps);
  State s;
  s.x = sim.particles().position_m;
  s.v = sim.particles().velocity_m_per_s;
  s.w = sim.particles().angular_velocity_rad_per_s;
  s.id = sim.particles().id;
  s.d = sim.Diagnostics();
  s.builds = sim.neighbor_list().builds();
  return s;
}

bool BitIdentical(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(Vec3)) == 0;
}

// Each configuration is run twice, once per process, and shared by the tests.
const State& Cached(int threads, int repeat) {
  static std::map<std::pair<int, int>, State> runs;
  const auto key = std::pair{threads, repeat};
  if (!runs.contains(key)) runs.emplace(key, RunBed(threads, 99));
  return runs.at(key);
}

class Determinism : public ::testing::TestWithParam<int> {};

TEST_P(Determinism, SameInputsAndThreadsGiveBitIdenticalStates) {
  const int threads = GetParam();
  const State& a = Cached(threads, 0);
  const State& b = Cached(threads, 1);
  const CollisionCounters& c = a.d.collisions;
  std::printf("[measured] %d thread(s), %ld steps: %ld pair and %ld wall impacts, %d touching pairs, "
              "%ld neighbour builds\n",
              threads, kSteps, static_cast<long>(c.particle_impacts),
              static_cast<long>(c.wall_impacts[0] + c.wall_impacts[1] + c.wall_impacts[2]),
              a.d.particle_contacts, a.builds);
  // The run must actually exercise contacts and rebuilds (with sorting).
  ASSERT_GT(c.particle_impacts, 200);
  ASSERT_GT(a.builds, 10);
  EXPECT_TRUE(BitIdentical(a.x, b.x));
  EXPECT_TRUE(BitIdentical(a.v, b.v));
  EXPECT_TRUE(BitIdentical(a.w, b.w));
  EXPECT_TRUE(a.id == b.id);
  EXPECT_EQ(a.d.translational_kinetic_energy_J, b.d.translational_kinetic_energy_J);
  EXPECT_EQ(a.d.rotational_kinetic_energy_J, b.d.rotational_kinetic_energy_J);
  EXPECT_EQ(a.d.collisions.particle_impacts, b.d.collisions.particle_impacts);
  EXPECT_EQ(a.d.collisions.max_impact_speed_m_per_s, b.d.collisions.max_impact_speed_m_per_s);
  EXPECT_EQ(a.d.particle_contacts, b.d.particle_contacts);
  EXPECT_EQ(a.d.wall_contacts, b.d.wall_contacts);
}

INSTANTIATE_TEST_SUITE_P(Threads, Determinism, ::testing::Values(1, 2));

TEST(Determinism, ThreadCountChangesOnlyTheRounding) {
  // Not required to be bit-identical (the force sums may change order), but
  // the runs must be the same physics: after 500 steps of a chaotic bed the
  // states agree far better than the particle size.
  const State& one = Cached(1, 0);
  const State& two = Cached(2, 0);
  ASSERT_TRUE(one.id == two.id) << "the spatial sort should not depend on the threads this early";
  double max_dx = 0.0;
  for (std::size_t i = 0; i < one.x.size(); ++i) max_dx = std::max(max_dx, (one.x[i] - two.x[i]).norm());
  std::printf("[measured] 1 vs 2 threads after %ld steps: max |dx| = %.3e m, bit-identical: %s\n", kSteps,
              max_dx, BitIdentical(one.x, two.x) ? "yes" : "no");
  constexpr double kChaosBound_m = 1e-6;  // 1/500 of a radius
  EXPECT_LT(max_dx, kChaosBound_m);
}

TEST(Determinism, DifferentSeedsGiveDifferentRuns) {
  const State other = RunBed(1, 100);
  EXPECT_FALSE(BitIdentical(Cached(1, 0).x, other.x));
}

}  // namespace
}  // namespace tribo::dem
