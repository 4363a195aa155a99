// The distributions of tribo/calibration/statistics.hpp against tabulated
// values and against each other.
#include "tribo/calibration/statistics.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tribo::calibration {
namespace {

TEST(Statistics, TheChiSquareQuantileInvertsItsTail) {
  // Tabulated: chi^2_{0.95}(1) = 3.841459, chi^2_{0.99}(10) = 23.209251, chi^2_{0.025}(40) = 24.433039.
  EXPECT_NEAR(ChiSquareUpperQuantile(0.05, 1), 3.841459, 1e-6);
  EXPECT_NEAR(ChiSquareUpperQuantile(0.01, 10), 23.209251, 1e-6);
  EXPECT_NEAR(ChiSquareUpperQuantile(0.975, 40), 24.433039, 1e-6);
  for (const double dof : {1.0, 3.0, 17.0, 300.0})
    for (const double p : {1e-6, 0.01, 0.5, 0.99})
      EXPECT_NEAR(ChiSquareSurvival(ChiSquareUpperQuantile(p, dof), dof), p, 1e-9 * std::max(p, 1e-3)) << dof;
}

TEST(Statistics, TheNormalQuantileIsTabulated) {
  EXPECT_NEAR(NormalUpperQuantile(0.025), 1.959964, 1e-6);
  EXPECT_NEAR(NormalUpperQuantile(0.975), -1.959964, 1e-6);
  EXPECT_NEAR(NormalUpperQuantile(1e-7), 5.199338, 1e-6);
  EXPECT_DOUBLE_EQ(NormalUpperQuantile(0.5), 0.0);
  EXPECT_NEAR(NormalSurvival(1.0), 0.158655254, 1e-9);
}

TEST(Statistics, TheFAndTTailsAreTabulated) {
  // F_{0.95}(1, 10) = 4.964603, F_{0.99}(5, 20) = 4.102685; t_{0.975}(2) = 4.302653.
  EXPECT_NEAR(FSurvival(4.964603, 1, 10), 0.05, 1e-6);
  EXPECT_NEAR(FSurvival(4.102685, 5, 20), 0.01, 1e-6);
  EXPECT_NEAR(StudentTTwoSided(4.302653, 2), 0.05, 1e-6);
  // t^2 with nu dof is F(1, nu); F(d, infinity) tends to chi^2(d) / d.
  EXPECT_NEAR(StudentTTwoSided(2.5, 7), FSurvival(6.25, 1, 7), 1e-12);
  EXPECT_NEAR(FSurvival(2.0, 4, 1e7), ChiSquareSurvival(8.0, 4), 1e-5);
  EXPECT_DOUBLE_EQ(FSurvival(0.0, 3, 9), 1.0);
  EXPECT_TRUE(std::isnan(FSurvival(std::nan(""), 3, 9)));
  EXPECT_TRUE(std::isnan(FSurvival(2.0, 3, 0)));
  EXPECT_TRUE(std::isnan(StudentTTwoSided(1.0, 0)));
  // I_x(a, b) = 1 - I_{1-x}(b, a); I_x(1, 1) = x.
  EXPECT_NEAR(RegularizedBeta(0.3, 2.5, 4.0), 1.0 - RegularizedBeta(0.7, 4.0, 2.5), 1e-13);
  EXPECT_NEAR(RegularizedBeta(0.37, 1.0, 1.0), 0.37, 1e-14);
}

TEST(Statistics, TheClopperPearsonIntervalIsTabulated) {
  // 0 of 100: [0, 0.0362] (the "rule of three" gives 0.03 one-sided at 95 %);
  // 2 of 100: [0.00243, 0.0704]; 50 of 100: [0.3983, 0.6017].
  const RateInterval none = ClopperPearson(0, 100);
  EXPECT_EQ(none.lower, 0.0);
  EXPECT_NEAR(none.upper, 0.0362, 1e-4);
  const RateInterval two = ClopperPearson(2, 100);
  EXPECT_NEAR(two.rate, 0.02, 1e-15);
  EXPECT_NEAR(two.lower, 0.00243, 1e-5);
  EXPECT_NEAR(two.upper, 0.0704, 1e-4);
  const RateInterval half = ClopperPearson(50, 100);
  EXPECT_NEAR(half.lower, 0.3983, 1e-4);
  EXPECT_NEAR(half.upper, 0.6017, 1e-4);
  EXPECT_EQ(ClopperPearson(30, 30).upper, 1.0);
  EXPECT_TRUE(std::isnan(ClopperPearson(3, 2).rate));
}

}  // namespace
}  // namespace tribo::calibration
