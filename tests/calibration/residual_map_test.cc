// The baseline's residual map and the tests of its structure
// (detail/residual_map.hpp) on small hand-made layouts.
#include "tribo/calibration/detail/residual_map.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tribo::calibration::detail {
namespace {

// One humidity, one mass loading, readings at times 1..n with sigma 1.
Layout Series(const std::vector<double>& readings, double rh = 50.0, double mass = 0.1) {
  ExperimentTable t;
  for (std::size_t k = 0; k < readings.size(); ++k) {
    Measurement m;
    m.rh_percent = rh;
    m.mass_loading_g = mass;
    m.time_s = static_cast<double>(k + 1);
    m.q_per_m_uC_per_kg = readings[k];
    m.sigma_uC_per_kg = 1.0;
    t.rows.push_back(m);
  }
  return MakeLayout(t);
}

TEST(NormalUpper, MatchesTheNormalTail) {
  EXPECT_DOUBLE_EQ(NormalUpper(0.0), 0.5);
  EXPECT_NEAR(NormalUpper(1.959964), 0.025, 1e-7);
  EXPECT_NEAR(NormalUpper(-1.644854), 0.95, 1e-7);
}

TEST(Correlation, PerfectAndAbsentAndTooShort) {
  const auto [r, p] = Correlation({1, 2, 3, 4, 5, 6}, {2, 4, 6, 8, 10, 12});
  EXPECT_NEAR(r, 0.999999, 1e-12);  // clamped below 1
  EXPECT_LT(p, 1e-6);
  EXPECT_EQ(Correlation({1, 2, 3}, {1, 2, 3}), (std::pair<double, double>{0.0, 1.0}));
  EXPECT_EQ(Correlation({1, 2, 3, 4}, {5, 5, 5, 5}), (std::pair<double, double>{0.0, 1.0}));
}

TEST(PhaseOf, QuarterAndSixTenths) {
  EXPECT_STREQ(PhaseOf(0.0, 10.0), "start");
  EXPECT_STREQ(PhaseOf(2.49, 10.0), "start");
  EXPECT_STREQ(PhaseOf(2.5, 10.0), "rise");
  EXPECT_STREQ(PhaseOf(5.99, 10.0), "rise");
  EXPECT_STREQ(PhaseOf(6.0, 10.0), "plateau");
  EXPECT_STREQ(PhaseOf(10.0, 10.0), "plateau");
}

TEST(ResidualMap, OneCellPerPhaseWithItsMeanAndSignificance) {
  // Times 1..8 of t_max 8: start 1 (t < 2), rise 2-4 (t < 4.8), plateau 5-8.
  const Layout L = Series({-1, -2, -3, -4, -5, -6, -7, -8});
  std::vector<double> predicted = L.y;
  for (std::size_t i = 4; i < 8; ++i) predicted[i] -= 2.0;  // the model 2 sigma beyond on the plateau
  const std::vector<ResidualCell> map = ResidualMap(L, predicted);
  ASSERT_EQ(map.size(), 3u);
  EXPECT_EQ(map[0].phase, "start");
  EXPECT_EQ(map[0].readings, 1);
  EXPECT_EQ(map[1].phase, "rise");
  EXPECT_EQ(map[1].readings, 3);
  EXPECT_EQ(map[1].mean_sigma, 0.0);
  EXPECT_EQ(map[2].phase, "plateau");
  EXPECT_EQ(map[2].readings, 4);
  EXPECT_DOUBLE_EQ(map[2].mean_sigma, -2.0);
  EXPECT_DOUBLE_EQ(map[2].z, -4.0);  // -2 sqrt(4)
  // |model| above |reading| by 2 of the series' largest |reading|, 8.
  EXPECT_DOUBLE_EQ(map[2].mean_relative, 0.25);
}

TEST(StructureTests, RunsAndTrendsOfTheResiduals) {
  const Layout L = Series(std::vector<double>(20, 0.0));
  std::vector<double> alternating(20), trend(20);
  for (std::size_t i = 0; i < 20; ++i) {
    alternating[i] = i % 2 ? 1.0 : -1.0;
    trend[i] = static_cast<double>(i) - 9.5;
  }
  const auto white = StructureTests(L, alternating);
  ASSERT_EQ(white.size(), 4u);
  EXPECT_EQ(white[0].name, "runs of one sign");
  EXPECT_EQ(white[0].statistic, 20.0);
  EXPECT_GT(white[0].p_value, 0.5) << "alternating signs: as many runs as can be";
  EXPECT_EQ(white[1].name, "trend with time");
  const auto shaped = StructureTests(L, trend);
  EXPECT_EQ(shaped[0].statistic, 2.0);
  EXPECT_LT(shaped[0].p_value, 1e-3) << "two runs in twenty readings";
  EXPECT_GT(shaped[1].statistic, 0.99);
  EXPECT_LT(shaped[1].p_value, 1e-6);
  EXPECT_EQ(shaped[2].p_value, 1.0) << "one mass loading: no trend to test";
  const auto same_sign = StructureTests(L, std::vector<double>(20, 1.0));
  EXPECT_EQ(same_sign[0].meaning, "every residual has the same sign");
  EXPECT_EQ(same_sign[0].p_value, 0.0);
}

}  // namespace
}  // namespace tribo::calibration::detail
