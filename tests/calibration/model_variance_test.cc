// The model variance over realizations (model_variance.hpp): the mean and the
// (n - 1) variance of q/m per eV over the packings, and the readings' sigma
// with (Delta phi)^2 times that variance added.
#include "tribo/calibration/model_variance.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace tribo::calibration {
namespace {

TEST(ModelVariance, MeanAndVarianceOverTheRealizations) {
  const BedCondition bed{0.5, 0.0, 0.0};
  const std::map<BedCondition, std::vector<ChargingResponse>> runs = {
      {bed, {{{0.0, 10.0}, {0.0, -4.0}}, {{0.0, 10.0}, {0.0, -6.0}}, {{0.0, 10.0}, {0.0, -8.0}}}}};
  std::map<BedCondition, ChargingResponse> mean, variance;
  MeanAndVariance(runs, mean, variance);
  EXPECT_DOUBLE_EQ(mean.at(bed).q_per_m_uC_per_kg_per_eV[1], -6.0);
  EXPECT_DOUBLE_EQ(variance.at(bed).q_per_m_uC_per_kg_per_eV[1], 4.0);  // ((2^2 + 0 + 2^2) / 2)
  EXPECT_DOUBLE_EQ(variance.at(bed).q_per_m_uC_per_kg_per_eV[0], 0.0);

  std::map<BedCondition, ChargingResponse> one_mean, none;
  MeanAndVariance({{bed, {runs.at(bed).front()}}}, one_mean, none);
  EXPECT_TRUE(none.empty()) << "one realization has no model variance";
}

TEST(ModelVariance, IsAddedToEachReadingsSigmaSquared) {
  const BedCondition bed{0.5, 0.0, 0.0};
  const std::map<BedCondition, ChargingResponse> variance = {{bed, {{0.0, 10.0}, {0.0, 4.0}}}};
  Measurement m;
  m.mass_loading_g = 0.5;
  m.time_s = 5.0;  // variance 2 there (linear between the samples)
  m.sigma_uC_per_kg = 1.0;
  const std::vector<Measurement> rows{m};
  const auto out = WithModelVariance(rows, 0.5, variance);
  EXPECT_DOUBLE_EQ(out[0].sigma_uC_per_kg, std::sqrt(1.0 + 0.25 * 2.0));
  EXPECT_DOUBLE_EQ(WithModelVariance(rows, 0.5, {})[0].sigma_uC_per_kg, 1.0);
}

}  // namespace
}  // namespace tribo::calibration
