// The one fidelity check of fit and diagnose (fidelity_check.hpp): the
// difference in sigma at each reading, its RMS and largest magnitude, and the
// flag above the threshold (an option).
#include "tribo/calibration/fidelity_check.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "tribo/calibration/dem_correction.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

// Readings whose (model - DEM) / sigma are the given values.
std::vector<FidelityReading> Differences(std::initializer_list<double> sigmas) {
  std::vector<FidelityReading> out;
  double t = 0.0;
  for (const double d : sigmas) {
    t += 1.0;
    out.push_back({50.0, 0.5, t, 10.0 + 2.0 * d, 10.0, 2.0, 0.0});
  }
  return out;
}

TEST(FidelityCheck, TheDifferencesTheirRmsAndTheLargest) {
  const FidelityCheck c = CompareWithDem(Differences({0.3, -0.4}));
  ASSERT_EQ(c.readings.size(), 2u);
  // The readings' q/m are 10 + 2 d: d comes back to rounding.
  EXPECT_NEAR(c.readings[0].difference_sigma, 0.3, 1e-14);
  EXPECT_NEAR(c.readings[1].difference_sigma, -0.4, 1e-14);
  EXPECT_NEAR(c.rms_sigma, std::sqrt((0.09 + 0.16) / 2.0), 1e-14);
  EXPECT_NEAR(c.max_abs_sigma, 0.4, 1e-14);
  EXPECT_FALSE(c.flagged);  // 0.354 sigma RMS, below 0.5
  EXPECT_EQ(c.threshold_rms_sigma, 0.5);
}

TEST(FidelityCheck, FlagsAboveItsThresholdOnly) {
  EXPECT_TRUE(CompareWithDem(Differences({0.6, -0.6})).flagged);
  EXPECT_FALSE(CompareWithDem(Differences({0.5, -0.5})).flagged);  // at the threshold: not above it
  FidelityOptions strict;
  strict.threshold_rms_sigma = 0.2;
  const FidelityCheck c = CompareWithDem(Differences({0.3, -0.3}), strict);
  EXPECT_TRUE(c.flagged);
  EXPECT_EQ(c.threshold_rms_sigma, 0.2);
}

TEST(FidelityCheck, OptionsOutOfRangeAreRefusedByName) {
  FidelityOptions zero;
  zero.threshold_rms_sigma = 0.0;
  EXPECT_EQ(zero.Validate(), "threshold_rms_sigma must be finite and > 0; got 0");
  EXPECT_THROW(CompareWithDem(Differences({0.1}), zero), ConfigError);
  DemCorrectionOptions none;
  none.max_rounds = 0;
  EXPECT_EQ(none.Validate(), "max_rounds must be >= 1; got 0");
  EXPECT_EQ(DemCorrectionOptions{}.Validate(), "");
}

TEST(FidelityCheck, NoReadingIsNoRmsAndNoFlag) {
  const FidelityCheck c = CompareWithDem({});
  EXPECT_TRUE(std::isnan(c.rms_sigma));
  EXPECT_FALSE(c.flagged);
  EXPECT_EQ(c.max_abs_sigma, 0.0);
}

}  // namespace
}  // namespace tribo::calibration
