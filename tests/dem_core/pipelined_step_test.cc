// The one-pass step (SimulationOptions::pipelined_step) against the two-pass
// step: the same forces in the same order, so the same trajectory bit for
// bit, at one and two threads, with charging (wall and pair charge events)
// on. The beds are large enough that a thread's block is longer than the
// list's partner offset (the pipelined path with a head), and the runs long
// enough for many list builds and sorts in between.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

#include "tribo/dem/insertion.hpp"
#include "tribo/dem/simulation.hpp"

namespace tribo::dem {
namespace {

struct Outcome {
  ParticleArrays p;
  BedDiagnostics d;
  std::vector<double> wall_charge_C;
  long builds = 0;
  std::int64_t pipelined = 0;
  std::uint32_t partner_offset = 0;
};

Outcome RunBed(bool pipelined, int threads, bool charging, long steps) {
  SimulationOptions o;
  o.container = CylinderContainer{0.01, 0.012};
  o.vibration = Vibration{1.5e-3, 40.0};
  o.num_threads = threads;
  o.pipelined_step = pipelined;
  o.pipelined_step_min_particles = 0;  // the defaults leave beds this small, and two threads, two-pass
  o.pipelined_step_max_threads = 2;
  if (charging) {
    o.charging.enabled = true;
    o.charging.acceleration = 100.0;
    o.charging.electrostatic_forces = true;
  }
  InsertionOptions ins;
  ins.count = 1500;
  ins.radius_min_m = 0.4e-3;
  ins.radius_max_m = 0.5e-3;
  ins.z_max_m = 0.006;
  ins.min_gap_m = 5e-6;
  ins.seed = 7;
  ParticleArrays p = InsertRandomPacking(ins, o.container, o.particle_material.density_kg_per_m3);
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (std::size_t i = 0; i < p.size(); ++i) p.velocity_m_per_s[i] = Vec3(u(rng), u(rng), u(rng));
  Simulation sim(o, std::move(p));
  sim.SetVibration(true);
  sim.Run(steps);
  Outcome out;
  out.p = sim.particles();
  out.d = sim.Diagnostics();
  if (sim.wall_charge()) out.wall_charge_C.assign(sim.wall_charge()->charge_C().begin(), sim.wall_charge()->charge_C().end());
  out.builds = sim.neighbor_list().builds();
  out.pipelined = sim.pipelined_steps();
  out.partner_offset = sim.neighbor_list().max_partner_offset();
  return out;
}

template <class T>
bool Same(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

class PipelinedStep : public ::testing::TestWithParam<std::tuple<int, bool>> {};

TEST_P(PipelinedStep, GivesTheTwoPassTrajectoryBitForBit) {
  const auto [threads, charging] = GetParam();
  constexpr long kSteps = 600;
  const Outcome one = RunBed(true, threads, charging, kSteps);
  const Outcome two = RunBed(false, threads, charging, kSteps);
  std::printf("[measured] %d thread(s), charging %s: %ld of %ld steps pipelined, %ld list builds, "
              "partner offset %u of %zu particles, %ld pair impacts, %ld charge transfers\n",
              threads, charging ? "on" : "off", static_cast<long>(one.pipelined), kSteps, one.builds,
              one.partner_offset, one.p.size(), static_cast<long>(one.d.collisions.particle_impacts),
              static_cast<long>(one.d.charge_transfers));
  // Both paths must have run, through list builds and contacts; with two
  // threads each block (750 rows) must be longer than the head.
  ASSERT_GT(one.pipelined, kSteps / 2);
  ASSERT_LT(one.pipelined, kSteps);
  EXPECT_EQ(two.pipelined, 0);
  ASSERT_GT(one.builds, 10);
  ASSERT_GT(one.d.collisions.particle_impacts, 500);
  if (threads == 2) {
    ASSERT_LT(one.partner_offset, 750u);
  }
  if (charging) {
    ASSERT_GT(one.d.charge_transfers, 100);
  }
  EXPECT_EQ(one.builds, two.builds);
  EXPECT_TRUE(one.p.id == two.p.id);
  EXPECT_TRUE(Same(one.p.position_m, two.p.position_m));
  EXPECT_TRUE(Same(one.p.velocity_m_per_s, two.p.velocity_m_per_s));
  EXPECT_TRUE(Same(one.p.angular_velocity_rad_per_s, two.p.angular_velocity_rad_per_s));
  EXPECT_TRUE(Same(one.p.force_N, two.p.force_N));
  EXPECT_TRUE(Same(one.p.torque_N_m, two.p.torque_N_m));
  EXPECT_TRUE(Same(one.p.charge_C, two.p.charge_C));
  EXPECT_TRUE(Same(one.wall_charge_C, two.wall_charge_C));
  EXPECT_EQ(one.d.collisions.particle_impacts, two.d.collisions.particle_impacts);
  EXPECT_EQ(one.d.collisions.wall_impacts, two.d.collisions.wall_impacts);
  EXPECT_EQ(one.d.collisions.wall_impact_speed_sum_m_per_s, two.d.collisions.wall_impact_speed_sum_m_per_s);
  EXPECT_EQ(one.d.charge_transfers, two.d.charge_transfers);
}

INSTANTIATE_TEST_SUITE_P(ThreadsAndCharging, PipelinedStep,
                         ::testing::Combine(::testing::Values(1, 2), ::testing::Values(false, true)));

}  // namespace
}  // namespace tribo::dem
