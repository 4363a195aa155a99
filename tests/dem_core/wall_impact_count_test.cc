// Tests of WallContamination's impact count (wall_impact_count.hpp): the
// factor comes from the impacts before the contact, which then counts alpha.
#include "tribo/dem/wall_impact_count.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

namespace tribo::dem {
namespace {

TEST(WallImpactCount, FactorFromEarlierImpactsThenCountsAlpha) {
  const ChargeMechanisms m(ChargeSubModels{
      std::make_shared<WallContamination>(WallContamination::Options{0.5, 1000.0})});
  double impacts = 0.0;
  EXPECT_EQ(CountWallImpact(m, impacts, 200.0), 1.0);  // a clean patch
  EXPECT_EQ(impacts, 200.0);
  const double second = CountWallImpact(m, impacts, 200.0);
  EXPECT_NEAR(second, 1.0 - 0.5 * (1.0 - std::exp(-0.2)), 1e-15);
  EXPECT_EQ(impacts, 400.0);
}

TEST(WallImpactCount, WithoutContaminationTheFactorIsOne) {
  double impacts = 1e9;
  EXPECT_EQ(CountWallImpact(ChargeMechanisms{}, impacts, 1.0), 1.0);
  EXPECT_EQ(impacts, 1e9 + 1.0);
}

}  // namespace
}  // namespace tribo::dem
