// Charge histograms on fixed edges: the edges, the bin of every kind of
// charge (inside, on an edge, outside, NaN), and counts that add up to N.
#include "tribo/dem/charge_histogram.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <vector>

#include "tribo/dem/errors.hpp"

namespace tribo::dem {
namespace {

TEST(SymmetricChargeBinEdges, EqualBinsAntisymmetricWithZeroAnEdge) {
  const double limit = 3.2e-11;
  const auto edges = SymmetricChargeBinEdges_C(limit, 64);
  ASSERT_EQ(edges.size(), 65u);
  EXPECT_EQ(edges.front(), -limit);
  EXPECT_EQ(edges.back(), limit);
  EXPECT_EQ(edges[32], 0.0);
  for (std::size_t k = 0; k < edges.size(); ++k) {
    EXPECT_EQ(edges[64 - k], -edges[k]) << k;  // bit-exact
    if (k > 0) {
      EXPECT_NEAR(edges[k] - edges[k - 1], limit / 32.0, 1e-15 * limit) << k;
    }
  }
  // An odd count puts 0 at the centre of the middle bin.
  const auto odd = SymmetricChargeBinEdges_C(1.0, 5);
  EXPECT_NEAR(odd[2], -0.2, 1e-15);
  EXPECT_NEAR(odd[3], 0.2, 1e-15);
  EXPECT_THROW(SymmetricChargeBinEdges_C(0.0, 64), ConfigError);
  EXPECT_THROW(SymmetricChargeBinEdges_C(std::numeric_limits<double>::infinity(), 64), ConfigError);
  EXPECT_THROW(SymmetricChargeBinEdges_C(1e-11, 0), ConfigError);
}

TEST(DefaultChargeHistogramLimit, IsTwiceTheSaturationChargeOfTheLargestSphere) {
  ChargingOptions o;
  o.work_function_difference_eV = 0.5;
  const double r = 0.5e-3;
  // q_sat = -(V_c/delta_c) 4 pi eps0 r^2 / (1 + beta), beta = 0.6 for eps_r = 4:
  // 1e6 V/m x 4 pi 8.854e-12 x 2.5e-7 / 1.6 = 1.739e-11 C (DESIGN.md 2.7: ~1.7e-11 C).
  const double q_sat = 0.5 / 500e-9 * 4.0 * kPi * kVacuumPermittivity_F_per_m * r * r / 1.6;
  EXPECT_NEAR(DefaultChargeHistogramLimit_C(o, r), 2.0 * q_sat, 1e-12 * q_sat);
  // The sign of Delta phi does not matter; 0 eV falls back to the 1 eV scale.
  o.work_function_difference_eV = -0.5;
  EXPECT_NEAR(DefaultChargeHistogramLimit_C(o, r), 2.0 * q_sat, 1e-12 * q_sat);
  o.work_function_difference_eV = 0.0;
  EXPECT_NEAR(DefaultChargeHistogramLimit_C(o, r), 4.0 * q_sat, 1e-12 * q_sat);
}

TEST(HistogramOfCharges, BinsAKnownSetOfCharges) {
  // Edges -4, -2, 0, 2, 4 (x 1e-12 C): bins [-4,-2), [-2,0), [0,2), [2,4).
  const auto edges = SymmetricChargeBinEdges_C(4e-12, 4);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<double> charges = {
      -5e-12,   // underflow
      -4e-12,   // the lowest edge belongs to bin 0
      -3e-12,   // bin 0
      -2e-12,   // an inner edge starts its bin: bin 1
      -1e-15,   // bin 1 (negative, however small)
      0.0,      // bin 2
      0.0,      // bin 2
      1.9e-12,  // bin 2
      3.999e-12,  // bin 3
      4e-12,    // the highest edge: overflow
      1e-9,     // overflow
      -std::numeric_limits<double>::infinity(),  // underflow
      nan,      // underflow (counted, so the total stays N)
  };
  const ChargeHistogram h = HistogramOfCharges(charges, edges);
  EXPECT_EQ(h.counts, (std::vector<std::int64_t>{2, 2, 3, 1}));
  EXPECT_EQ(h.underflow, 3);
  EXPECT_EQ(h.overflow, 2);
  EXPECT_EQ(h.Total(), static_cast<std::int64_t>(charges.size()));
}

TEST(HistogramOfCharges, CountsSumToNForASpreadOfCharges) {
  // 10,001 charges from -1.5 to +1.5 limits: inside, outside, and on edges.
  const double limit = 1e-11;
  const auto edges = SymmetricChargeBinEdges_C(limit, 64);
  std::vector<double> charges;
  for (int k = -5000; k <= 5000; ++k) charges.push_back(1.5 * limit * k / 5000.0);
  const ChargeHistogram h = HistogramOfCharges(charges, edges);
  EXPECT_EQ(h.Total(), 10001);
  // |q| > limit for |k| >= 3334: 1667 on each side.
  EXPECT_EQ(h.underflow, 1667);
  EXPECT_EQ(h.overflow, 1667);
  EXPECT_EQ(std::accumulate(h.counts.begin(), h.counts.end(), std::int64_t{0}), 10001 - 2 * 1667);
  // Bins [0, 32) hold exactly the negative charges inside the range.
  const auto negative_inside = std::count_if(charges.begin(), charges.end(), [&](double q) { return q < 0 && q >= -limit; });
  EXPECT_EQ(std::accumulate(h.counts.begin(), h.counts.begin() + 32, std::int64_t{0}), negative_inside);
}

TEST(ValidateChargeBinEdges, RefusesTooFewOrUnorderedEdges) {
  EXPECT_EQ(ValidateChargeBinEdges(std::vector<double>{-1.0, 1.0}), "");
  EXPECT_NE(ValidateChargeBinEdges(std::vector<double>{1.0}), "");
  EXPECT_NE(ValidateChargeBinEdges(std::vector<double>{-1.0, 1.0, 1.0}), "");
  EXPECT_NE(ValidateChargeBinEdges(std::vector<double>{-1.0, std::numeric_limits<double>::quiet_NaN()}), "");
}

}  // namespace
}  // namespace tribo::dem
