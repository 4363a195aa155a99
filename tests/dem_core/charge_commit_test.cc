// Tests of the DEM's charge commit (charge_commit.hpp) on beds of one and two
// spheres without fields: the area increments, a wall contact's implicit
// update and its charge on the wall, a pair's exchange, the relaxation and
// the initial charge with their ledger.
#include "tribo/dem/charge_commit.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <vector>

namespace tribo::dem {
namespace {

TEST(ChargeCommit, AreaIncrementsFollowTheAreaLaw) {
  ContactAreaLaw every, only_new;
  only_new.only_new_area = true;
  double last = 0.0, max = 0.0;
  EXPECT_EQ(AreaIncrement_m2(every, 2e-9, last, max), 2e-9);
  EXPECT_EQ(AreaIncrement_m2(every, 1e-9, last, max), 0.0);  // unloading moves nothing
  EXPECT_EQ(AreaIncrement_m2(every, 1.5e-9, last, max), 1.5e-9 - 1e-9);  // every growth counts
  last = max = 0.0;
  EXPECT_EQ(AreaIncrement_m2(only_new, 2e-9, last, max), 2e-9);
  EXPECT_EQ(AreaIncrement_m2(only_new, 1e-9, last, max), 0.0);
  EXPECT_EQ(AreaIncrement_m2(only_new, 1.5e-9, last, max), 0.0);  // below the largest area
  EXPECT_EQ(AreaIncrement_m2(only_new, 3e-9, last, max), 3e-9 - 2e-9);
  EXPECT_EQ(max, 3e-9);
}

// Charging without fields (V_c/delta_c and the self field drive each
// transfer), with the given sub-models.
struct FieldFreeBed {
  explicit FieldFreeBed(ChargeSubModels models = {}, int spheres = 1) {
    charging.enabled = true;
    charging.acceleration = 100.0;
    charging.particle_field = false;
    charging.wall_charge_field = false;
    charging.direct_contact_field = true;
    charging.mechanisms = std::move(models);
    for (int k = 0; k < spheres; ++k) particles.Add(Vec3(0.0 + 1.0e-3 * k, 0.0, 0.4999e-3), 0.5e-3, 950.0);
    wall_pending.assign(kNumWalls * particles.size(), 0.0);
    pair_pending.assign(1, 0.0);
    commit = ChargeCommit(charging, container, 1, ChargeCommit::AreaCorrections{0.3, 0.5}, particles.size(),
                          mesh.size());
  }
  ChargeCommit::Bed Bed(double vibration_time_s = 0.0) {
    return {particles, mesh, nullptr, pair_pending, wall_pending, vibration_time_s};
  }
  ChargingOptions charging;
  CylinderContainer container{0.010, 0.030};
  WallChargeMesh mesh{container, WallMeshOptions{}};
  ParticleArrays particles;
  std::vector<double> wall_pending, pair_pending;
  ChargeCommit commit;
};

TEST(ChargeCommit, AWallContactChargesImplicitlyAndTheWallTakesTheOpposite) {
  FieldFreeBed b;
  b.wall_pending[0] = 2e-9;  // sphere 0 at the base
  std::vector<ChargeEvent> events{ChargeEvent{0, static_cast<std::uint32_t>(Wall::kBase), true, 0}};
  ChargeCommit::Bed bed = b.Bed();
  b.commit.Gather(bed, events);
  EXPECT_TRUE(events.empty());
  EXPECT_EQ(b.wall_pending[0], 0.0);
  b.commit.Commit(bed, nullptr);
  const double transfer = 0.3 * 100.0 * 2e-9;  // c_A alpha dA
  const double expected = WallIncrement(transfer, SelfFieldPerCharge(0.5e-3, b.charging.ImageFactor()))(
      0.0, b.charging.ContactField_V_per_m());
  EXPECT_EQ(b.particles.charge_C[0], expected);
  EXPECT_LT(expected, 0.0);  // Delta phi > 0 charges the sphere negatively
  EXPECT_NEAR(b.mesh.TotalCharge_C(), -expected, 1e-12 * std::abs(expected));
  EXPECT_EQ(b.commit.charge_transfers(), 1);
}

TEST(ChargeCommit, APairExchangesChargeAndConservesIt) {
  FieldFreeBed b({}, 2);
  b.particles.charge_C[0] = -4e-12;
  b.pair_pending[0] = 1e-9;
  std::vector<ChargeEvent> events{ChargeEvent{0, 1, false, 0}};
  ChargeCommit::Bed bed = b.Bed();
  b.commit.Gather(bed, events);
  b.commit.Commit(bed, nullptr);
  const double q0 = b.particles.charge_C[0], q1 = b.particles.charge_C[1];
  EXPECT_GT(q0, -4e-12);  // the charged sphere gives some to its neutral partner
  EXPECT_LT(q1, 0.0);
  EXPECT_NEAR(q0 + q1, -4e-12, 1e-26);
  EXPECT_EQ(b.mesh.TotalCharge_C(), 0.0);
}

TEST(ChargeCommit, TheContactsWithoutPendingAreaCommitNothing) {
  FieldFreeBed b;
  std::vector<ChargeEvent> events{ChargeEvent{0, static_cast<std::uint32_t>(Wall::kBase), true, 0}};
  ChargeCommit::Bed bed = b.Bed();
  b.commit.Gather(bed, events);
  b.commit.Commit(bed, nullptr);
  EXPECT_EQ(b.particles.charge_C[0], 0.0);
  EXPECT_EQ(b.commit.charge_transfers(), 0);
}

TEST(ChargeCommit, RelaxationDecaysOnTheExperimentClockIntoTheLedger) {
  // tau = 100 s, alpha = 100: 0.01 s of vibration is 1 s of experiment time, f = exp(-0.01).
  FieldFreeBed b(ChargeSubModels{std::make_shared<ChargeLeakage>(ChargeLeakage::Options{100.0})});
  b.particles.charge_C[0] = -1e-11;
  ChargeCommit::Bed bed = b.Bed(0.01);
  b.commit.Relax(bed);
  const double f = std::exp(-0.01);
  EXPECT_NEAR(b.particles.charge_C[0], -1e-11 * f, 1e-25);
  EXPECT_NEAR(b.commit.ledger().leaked_C, -1e-11 * (1.0 - f), 1e-25);
}

TEST(ChargeCommit, TheInitialChargeIsGivenOnce) {
  FieldFreeBed b(ChargeSubModels{std::make_shared<InitialCharge>(InitialCharge::Options{-5.0, 0.0, 1})});
  EXPECT_TRUE(b.commit.GiveInitialCharge(b.particles));
  const double q = b.particles.charge_C[0];
  EXPECT_NEAR(q, -5.0e-6 * b.particles.mass_kg[0], 1e-12 * std::abs(q));  // (q/m)_0 in uC/kg
  EXPECT_EQ(b.commit.ledger().initial_C, q);
  EXPECT_FALSE(b.commit.GiveInitialCharge(b.particles));
  EXPECT_EQ(b.particles.charge_C[0], q);
}

}  // namespace
}  // namespace tribo::dem
