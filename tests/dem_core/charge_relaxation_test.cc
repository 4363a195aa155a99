// Tests of the relaxation clock shared by the DEM and the replay
// (charge_relaxation.hpp): exact exponential decay on the accelerated clock,
// intervals that compose, and the ledger's share.
#include "tribo/dem/charge_relaxation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

namespace tribo::dem {
namespace {

ChargeMechanisms Relaxing(double particle_tau_s, double wall_tau_s) {
  ChargeSubModels models;
  if (particle_tau_s > 0.0) models.push_back(std::make_shared<ChargeLeakage>(ChargeLeakage::Options{particle_tau_s}));
  if (wall_tau_s > 0.0)
    models.push_back(std::make_shared<WallChargeRelaxation>(WallChargeRelaxation::Options{wall_tau_s}));
  return ChargeMechanisms(std::move(models));
}

TEST(ChargeRelaxation, DecaysOnTheAcceleratedClock) {
  // tau = 100 s of experiment time, alpha = 50: 0.2 s of vibration is 10 s, f = exp(-0.1).
  ChargeRelaxation clock(50.0, Relaxing(100.0, 0.0));
  const ChargeDecay d = clock.AdvanceTo(0.2);
  EXPECT_TRUE(d.particles_decay);
  EXPECT_FALSE(d.wall_decays);
  EXPECT_NEAR(d.particle_factor, std::exp(-0.1), 1e-15);
  EXPECT_EQ(d.wall_factor, 1.0);
  EXPECT_EQ(clock.relaxed_until_s(), 0.2);
}

TEST(ChargeRelaxation, IntervalsComposeAndEmptyOnesDecayNothing) {
  ChargeRelaxation split(10.0, Relaxing(30.0, 7.0)), whole(10.0, Relaxing(30.0, 7.0));
  const ChargeDecay a = split.AdvanceTo(0.4), b = split.AdvanceTo(1.0), w = whole.AdvanceTo(1.0);
  EXPECT_NEAR(a.particle_factor * b.particle_factor, w.particle_factor, 1e-15);
  EXPECT_NEAR(a.wall_factor * b.wall_factor, w.wall_factor, 1e-15);
  const ChargeDecay none = split.AdvanceTo(1.0);  // no time has passed
  EXPECT_FALSE(none.particles_decay);
  EXPECT_FALSE(none.wall_decays);
  split.Restart();
  EXPECT_EQ(split.relaxed_until_s(), 0.0);
}

TEST(ChargeRelaxation, WithoutMechanismsNothingDecays) {
  ChargeRelaxation clock(100.0, ChargeMechanisms{});
  const ChargeDecay d = clock.AdvanceTo(5.0);
  EXPECT_FALSE(d.particles_decay);
  EXPECT_FALSE(d.wall_decays);
}

TEST(ChargeRelaxation, DecayGivesTheLedgerWhatTheChargeLoses) {
  double q = -3.0e-12;
  const double f = 0.75;
  const double taken = Decay(q, f);
  EXPECT_EQ(q, -3.0e-12 * 0.75);
  EXPECT_EQ(taken, -3.0e-12 * (1.0 - 0.75));
  EXPECT_NEAR(q + taken, -3.0e-12, 1e-27);  // conserved, to rounding
}

}  // namespace
}  // namespace tribo::dem
