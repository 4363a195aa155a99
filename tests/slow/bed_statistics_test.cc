// The vibrated-bed-4k benchmark against the LIGGGHTS 3.8 reference run
// (shared/peers/liggghts): per-period averages of the mean particle height
// and translational kinetic energy from the same starting packing.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::dem {
namespace {

// LIGGGHTS 1-rank figures (logs/avg_r1a.txt, fix ave/time 200 125 25000):
// periods 1 and 2 of the vibration after 25000 settling steps.
constexpr double kLiggghtsMeanZ_m[2] = {3.76245e-3, 3.87363e-3};
constexpr double kLiggghtsKeTransPerParticle_J[2] = {5.47197e-9, 5.79874e-9};
// After the 25000 settling steps (logs/log.r1a, step 25000).
constexpr double kLiggghtsSettledMeanZ_m = 2.6597338e-3;
// Same averages of KE_rot per particle and of base + side wall contacts.
constexpr double kLiggghtsKeRotPerParticle_J[2] = {5.80716e-11, 1.99985e-10};
constexpr double kLiggghtsWallContacts[2] = {92.664, 71.352};
// Two codes with the same contact law but different round-off grow apart in
// a chaotic bed; period averages of 125 samples are what can be compared.
// LIGGGHTS 1 rank vs 2 ranks differ by 0.2 % (mean z) and 0.5 % (KE).
constexpr double kRelTol = 0.05;
// Mean z and KE_trans over the first periods follow the bed's flight and
// hardly see the contact law: e = 0.7 instead of 0.8 moves them by < 1.1 %,
// mu = 0.1 instead of 0.3 by < 3.3 %, both inside kRelTol. The spin energy
// and the wall contacts do see it (e = 0.7: +17 % side/base contacts in
// period 2; mu = 0.1: -29 % KE_rot, -24 % contacts), while LIGGGHTS 1 vs 2
// ranks differ by 4.2 % (KE_rot) and 0.6 % (contacts). 10 % separates them.
constexpr double kContactLawRelTol = 0.10;

constexpr long kSettleSteps = 25'000;
constexpr long kStepsPerPeriod = 25'000;  // 0.05 s at dt = 2e-6 s, 20 Hz
constexpr long kSampleEvery = 200;

// data/configs/vibrated_bed_4k.toml, written out.
SimulationOptions VibratedBed4k() {
  SimulationOptions o;
  o.particle_material = Material{5.0e7, 0.4, 950.0};
  o.wall_material = Material{6.3e10, 0.22, 2500.0};
  o.particle_particle = ContactLaw{0.8, 0.3};
  o.particle_wall = ContactLaw{0.8, 0.3};
  o.container = CylinderContainer{0.015, 0.040};
  o.vibration = Vibration{1.5e-3, 20.0};
  o.gravity_m_per_s2 = 9.81;
  o.time_step_s = 2.0e-6;
  o.skin_m = 1.0e-4;
  o.num_threads = 1;
  if (const char* t = std::getenv("TRIBOCAL_TEST_THREADS")) o.num_threads = std::max(1, std::atoi(t));
  return o;
}

TEST(BedStatistics, VibratedBed4kMatchesLiggghtsPeriodAverages) {
  const std::string xyz = "/work/shared/peers/liggghts/init_4000.xyz";
  if (!std::filesystem::exists(xyz)) GTEST_SKIP() << xyz << " not present";
  const SimulationOptions o = VibratedBed4k();
  ParticleArrays p = ReadParticleFile(xyz, 0.5e-3, o.particle_material.density_kg_per_m3, &o.container);
  ASSERT_EQ(p.size(), 4000u);
  const double n = static_cast<double>(p.size());
  Simulation sim(o, std::move(p));

  const auto start = std::chrono::steady_clock::now();
  sim.Run(kSettleSteps);
  const BedDiagnostics settled = sim.Diagnostics();
  std::printf("[measured] after settling (%ld steps): mean z %.4f mm (LIGGGHTS %.4f), KE_trans/particle %.3e J "
              "(LIGGGHTS 1.50e-11), base/side contacts %d/%d (LIGGGHTS 565/244)\n",
              kSettleSteps, settled.centre_of_mass_height_m * 1e3, kLiggghtsSettledMeanZ_m * 1e3,
              settled.translational_kinetic_energy_J / n, settled.wall_contacts[0], settled.wall_contacts[2]);

  EXPECT_NEAR(settled.centre_of_mass_height_m, kLiggghtsSettledMeanZ_m, kRelTol * kLiggghtsSettledMeanZ_m);

  sim.SetVibration(true);
  double mean_z[2] = {0, 0}, ke[2] = {0, 0}, ke_rot[2] = {0, 0}, walls[2] = {0, 0};
  int samples[2] = {0, 0};
  for (long s = 1; s <= 2 * kStepsPerPeriod; ++s) {
    sim.Step();
    if (s % kSampleEvery) continue;
    // fix ave/time 200 125 25000: samples at steps 200 .. 25000 of each period.
    const int period = static_cast<int>((s - 1) / kStepsPerPeriod);
    const BedDiagnostics d = sim.Diagnostics();
    mean_z[period] += d.centre_of_mass_height_m;
    ke[period] += d.translational_kinetic_energy_J / n;
    ke_rot[period] += d.rotational_kinetic_energy_J / n;
    walls[period] += d.wall_contacts[0] + d.wall_contacts[2];
    ++samples[period];
  }
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("[timing] %d thread(s): %.1f s for %ld steps (%.2e particle-steps/s), %ld neighbour builds\n",
              o.num_threads, wall_s, kSettleSteps + 2 * kStepsPerPeriod,
              n * (kSettleSteps + 2 * kStepsPerPeriod) / wall_s, sim.neighbor_list().builds());
  for (int k = 0; k < 2; ++k) {
    ASSERT_EQ(samples[k], 125);
    mean_z[k] /= samples[k];
    ke[k] /= samples[k];
    ke_rot[k] /= samples[k];
    walls[k] /= samples[k];
    std::printf("[measured] period %d: mean z %.4f mm (LIGGGHTS %.4f, %+.2f %%), KE_trans/particle %.4e J "
                "(LIGGGHTS %.4e, %+.2f %%), KE_rot/particle %.3e J (LIGGGHTS %.3e, %+.2f %%), base+side "
                "contacts %.1f (LIGGGHTS %.1f, %+.2f %%)\n",
                k + 1, mean_z[k] * 1e3, kLiggghtsMeanZ_m[k] * 1e3, 100 * (mean_z[k] / kLiggghtsMeanZ_m[k] - 1),
                ke[k], kLiggghtsKeTransPerParticle_J[k], 100 * (ke[k] / kLiggghtsKeTransPerParticle_J[k] - 1),
                ke_rot[k], kLiggghtsKeRotPerParticle_J[k], 100 * (ke_rot[k] / kLiggghtsKeRotPerParticle_J[k] - 1),
                walls[k], kLiggghtsWallContacts[k], 100 * (walls[k] / kLiggghtsWallContacts[k] - 1));
    EXPECT_NEAR(mean_z[k], kLiggghtsMeanZ_m[k], kRelTol * kLiggghtsMeanZ_m[k]) << "period " << k + 1;
    EXPECT_NEAR(ke[k], kLiggghtsKeTransPerParticle_J[k], kRelTol * kLiggghtsKeTransPerParticle_J[k])
        << "period " << k + 1;
    EXPECT_NEAR(ke_rot[k], kLiggghtsKeRotPerParticle_J[k], kContactLawRelTol * kLiggghtsKeRotPerParticle_J[k])
        << "period " << k + 1;
    EXPECT_NEAR(walls[k], kLiggghtsWallContacts[k], kContactLawRelTol * kLiggghtsWallContacts[k])
        << "period " << k + 1;
  }
}

}  // namespace
}  // namespace tribo::dem
