// Tests of the condenser model's pieces (charge_transfer.hpp) that the DEM
// and the reduced replay share: the self field and the implicit increments.
#include "tribo/dem/charge_transfer.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tribo::dem {
namespace {

TEST(ChargeTransfer, SelfFieldIsTheSurfaceFieldWithItsImage) {
  const double r = 5e-4, beta = 0.6;
  const double surface = 1.0 / (4.0 * kPi * kVacuumPermittivity_F_per_m * r * r);
  EXPECT_NEAR(SelfFieldPerCharge(r, beta), (1.0 + beta) * surface, 1e-14 * surface);
  EXPECT_NEAR(SelfFieldPerCharge(r, 0.0), PairIncrement::SurfaceFieldPerCharge(r), 1e-14 * surface);
}

TEST(ChargeTransfer, RepeatedWallIncrementsSaturateAtTheSelfLimitedCharge) {
  // Without an external field q -> -(V_c/delta_c) / s (SaturationCharge_C).
  ChargingOptions o;
  const double r = 5e-4;
  const WallIncrement step(1e-9, SelfFieldPerCharge(r, o.ImageFactor()));
  double q = 0.0;
  for (int k = 0; k < 100000; ++k) q = step(q, o.ContactField_V_per_m());
  EXPECT_NEAR(q, SaturationCharge_C(o, r), 1e-9 * std::abs(SaturationCharge_C(o, r)));
}

}  // namespace
}  // namespace tribo::dem
