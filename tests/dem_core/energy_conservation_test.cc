// Velocity Verlet with elastic (e = 1), frictionless Hertz contacts conserves
// the total mechanical energy of a gas of spheres bouncing under gravity.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

#include "dem_test_support.hpp"
#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::dem {
namespace {

using test_support::TotalMechanicalEnergy_J;

// Verlet is symplectic: the energy error stays bounded, O(dt^2) inside a
// contact, and does not drift. Measured for this gas (0.05 s, ~330 impacts):
// max |dE|/E0 = 4.9e-4 at dt = 2e-6 s (the production step, t_c/15),
// 6.6e-5 at 1e-6 s, 1.5e-5 at 0.5e-6 s, 4.8e-6 at 0.25e-6 s. The test runs
// at 0.5e-6 s (t_c/60), where 1e-4 leaves a margin of ~5 for the longer run.
constexpr double kMaxRelativeEnergyDrift = 1e-4;
// Enough impacts that a systematic gain or loss per impact would show.
constexpr long kMinCollisions = 300;

struct GasRun {
  long collisions = 0;
  long samples = 0, contact_free_samples = 0;
  double max_drift = 0.0;               // max |E - E0| / E0 over all samples (elastic energy included)
  double max_drift_contact_free = 0.0;  // the same at instants without any contact
  double final_drift = 0.0;
};

GasRun RunGas(int num_threads) {
  SimulationOptions o;
  o.particle_particle = ContactLaw{1.0, 0.0};
  o.particle_wall = ContactLaw{1.0, 0.0};
  o.container = CylinderContainer{3.0e-3, 8.0e-3};
  o.gravity_m_per_s2 = kStandardGravity_m_per_s2;
  o.num_threads = num_threads;
  o.time_step_s = 0.5e-6;  // ~ 1/60 of the 1 m/s contact time (3.1e-5 s)

  InsertionOptions ins;
  ins.count = 30;
  ins.radius_min_m = ins.radius_max_m = 0.5e-3;
  ins.z_max_m = 7.0e-3;
  ins.seed = 7;
  ParticleArrays p = InsertRandomPacking(ins, o.container, o.particle_material.density_kg_per_m3);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  for (auto& v : p.velocity_m_per_s) v = Vec3(u(rng), u(rng), u(rng));

  Simulation sim(o, std::move(p));
  const auto start = std::chrono::steady_clock::now();
  const double e0 = TotalMechanicalEnergy_J(sim);
  GasRun r;
  constexpr long kSteps = 200'000;  // 0.1 s
  constexpr long kSampleEvery = 50;
  for (long s = 1; s <= kSteps; ++s) {
    sim.Step();
    if (s % kSampleEvery) continue;
    const double drift = std::abs(TotalMechanicalEnergy_J(sim) - e0) / e0;
    const BedDiagnostics d = sim.Diagnostics();
    const bool contact_free = d.particle_contacts == 0 && d.wall_contacts[0] == 0 &&
                              d.wall_contacts[1] == 0 && d.wall_contacts[2] == 0;
    ++r.samples;
    r.max_drift = std::max(r.max_drift, drift);
    if (contact_free) {
      ++r.contact_free_samples;
      r.max_drift_contact_free = std::max(r.max_drift_contact_free, drift);
    }
    r.final_drift = drift;
  }
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("[timing] %d thread(s): %.2f s\n", num_threads, wall_s);
  const CollisionCounters c = sim.Diagnostics().collisions;
  r.collisions = c.particle_impacts + c.wall_impacts[0] + c.wall_impacts[1] + c.wall_impacts[2];
  std::printf("[measured] %d thread(s): %ld impacts (%ld pair, %ld base, %ld lid, %ld side), "
              "max drift %.3e (all %ld samples, elastic energy included), %.3e (%ld contact-free "
              "samples), final %.3e, E0 = %.4e J\n",
              num_threads, r.collisions, static_cast<long>(c.particle_impacts),
              static_cast<long>(c.wall_impacts[0]), static_cast<long>(c.wall_impacts[1]),
              static_cast<long>(c.wall_impacts[2]), r.max_drift, r.samples, r.max_drift_contact_free,
              r.contact_free_samples, r.final_drift, e0);
  return r;
}

TEST(EnergyConservation, ElasticFrictionlessGasKeepsItsEnergy) {
  // One thread: the threaded force sum is covered by determinism_test, and
  // two spinning OpenMP threads on a busy 2-core machine are ~20x slower.
  const GasRun r = RunGas(1);
  EXPECT_GE(r.collisions, kMinCollisions) << "too few impacts for the test to mean anything";
  EXPECT_GT(r.contact_free_samples, 100);
  EXPECT_LT(r.max_drift, kMaxRelativeEnergyDrift);
  EXPECT_LT(r.max_drift_contact_free, kMaxRelativeEnergyDrift);
}

}  // namespace
}  // namespace tribo::dem
