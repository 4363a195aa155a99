// The error model (tribo/calibration/error_model.hpp): the Birge ratio's
// interval, the scale-free F-test, bad readings among many, and the pooled
// replicate variance whose false-alarm rate stays nominal where the
// standard errors of 2, 3 or 5 replicates do not.
#include "tribo/calibration/error_model.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "tribo/calibration/statistics.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

TEST(ErrorModel, TheBirgeRatioIntervalCoversTheTrueScale) {
  // sigma quoted 1.5x too small: the residuals' chi^2 over 60 readings is
  // about 2.25 x 60. The interval at 95 % covers 1.5 and excludes 1.
  const SigmaScale s = EstimateSigmaScale(2.25 * 60, 60);
  EXPECT_NEAR(s.birge_ratio, 1.5, 1e-12);
  EXPECT_LT(s.lower, 1.5);
  EXPECT_GT(s.upper, 1.5);
  EXPECT_TRUE(s.underestimated());
  EXPECT_FALSE(s.overestimated());
  // Coverage over many draws of chi^2(dof) times a true scale^2 of 0.7^2.
  std::mt19937_64 rng(7);
  std::chi_squared_distribution<double> chi2(25);
  int covered = 0;
  const int draws = 4000;
  for (int i = 0; i < draws; ++i) {
    const SigmaScale d = EstimateSigmaScale(0.49 * chi2(rng), 25);
    covered += d.lower <= 0.7 && 0.7 <= d.upper;
  }
  // 95 % nominal; the binomial SD over 4000 draws is 0.34 %.
  EXPECT_NEAR(covered / double(draws), 0.95, 0.012);
}

TEST(ErrorModel, TheScaleFreeTestIgnoresACommonScale) {
  // Multiplying every chi^2 by one factor (sigma off by a common scale)
  // leaves the F-test's p-value unchanged, where a likelihood-ratio test on
  // chi^2 would change by orders of magnitude.
  const double p = ScaleFreeImprovementPValue(80.0, 5, 60.0, 8, 60);
  EXPECT_NEAR(ScaleFreeImprovementPValue(80.0 * 2.5, 5, 60.0 * 2.5, 8, 60), p, 1e-14);
  // F = (20 / 3) / (60 / 52) = 5.778 with (3, 52) dof.
  EXPECT_NEAR(p, FSurvival((20.0 / 3.0) / (60.0 / 52.0), 3, 52), 1e-15);
  EXPECT_DOUBLE_EQ(ScaleFreeImprovementPValue(60.0, 5, 61.0, 8, 60), 1.0);
  EXPECT_TRUE(std::isnan(ScaleFreeImprovementPValue(60.0, 5, 50.0, 8, 8)));
}

TEST(ErrorModel, TheBadReadingThresholdHoldsItsFamilyRate) {
  // 60 readings at 5 %: |z| > 3.34 (two-sided 0.05/60).
  EXPECT_NEAR(BadReadingThreshold(60), NormalUpperQuantile(0.025 / 60), 1e-12);
  EXPECT_NEAR(BadReadingThreshold(60), 3.34, 0.01);
  std::mt19937_64 rng(11);
  std::normal_distribution<double> z;
  int with_any = 0;
  const int draws = 4000;
  std::vector<double> r(60);
  for (int d = 0; d < draws; ++d) {
    for (double& x : r) x = z(rng);
    with_any += !FindBadReadings(r).empty();
  }
  // At most 5 % of clean tables list a reading (Bonferroni is conservative:
  // 1 - (1 - 0.05/60)^60 = 4.9 %); SD over 4000 draws 0.34 %.
  EXPECT_LT(with_any / double(draws), 0.05 + 0.012);
  EXPECT_GT(with_any / double(draws), 0.05 - 0.02);
}

TEST(ErrorModel, OneReadingEightSigmaOffIsListedAndTheRestAreNot) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> z;
  std::vector<double> r(45);
  for (double& x : r) x = 0.8 * z(rng);
  r[17] = 8.0;
  r[30] = -6.5;
  const auto bad = FindBadReadings(r);
  ASSERT_EQ(bad.size(), 2u);
  EXPECT_EQ(bad[0].index, 17u);
  EXPECT_EQ(bad[1].index, 30u);
  EXPECT_DOUBLE_EQ(bad[1].z, -6.5);
}

// Null tables of C conditions with k replicates each and no sigma column:
// the true model's chi^2 against (a) the standard errors of the replicates
// and (b) the pooled variance with its F reference. Returns the fraction of
// draws whose p-value is below 1 %.
struct FalseAlarms {
  double standard_error = 0.0, pooled = 0.0;
};

FalseAlarms NullFalseAlarms(int replicates, int draws, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> unit;
  std::vector<double> truth;
  for (const double plateau : {-4.0, -8.0, -12.0, -16.0, -20.0})
    for (const double mass : {0.25, 0.5, 1.0})
      for (const double t : {10.0, 40.0, 160.0}) truth.push_back(plateau / std::sqrt(mass) * (1.0 - std::exp(-t / 40.0)));
  const double relative = 0.03, floor = 0.05;
  FalseAlarms out;
  for (int d = 0; d < draws; ++d) {
    std::vector<ReplicateGroup> groups;
    for (const double mu : truth) {
      const double sigma = std::hypot(relative * mu, floor);
      double sum = 0.0, sum2 = 0.0;
      std::vector<double> x(replicates);
      for (double& xi : x) sum += xi = mu + sigma * unit(rng);
      const double mean = sum / replicates;
      for (const double xi : x) sum2 += (xi - mean) * (xi - mean);
      groups.push_back({mean, sum2 / (replicates - 1), replicates});
    }
    double chi2_se = 0.0, chi2_pooled = 0.0;
    const PooledVariance pooled = FitPooledVariance(groups);
    for (std::size_t c = 0; c < truth.size(); ++c) {
      const double r = groups[c].mean_uC_per_kg - truth[c];
      chi2_se += r * r / (groups[c].sample_variance / replicates);
      const double s = pooled.SigmaOfMean(groups[c].mean_uC_per_kg, replicates);
      chi2_pooled += r * r / (s * s);
    }
    const int dof = static_cast<int>(truth.size());
    out.standard_error += ChiSquareSurvival(chi2_se, dof) < 0.01;
    out.pooled += pooled.GoodnessOfFitPValue(chi2_pooled, dof) < 0.01;
  }
  out.standard_error /= draws;
  out.pooled /= draws;
  return out;
}

TEST(ErrorModel, APooledVarianceKeepsTheFalseAlarmRateOfReplicatesNominal) {
  // 1 % nominal. The standard error of k replicates has k - 1 dof, so
  // residual / SE is Student-t and chi^2 against it fails far more often
  // (measured 100 %, 97 % and 65 % for 2, 3, 5). The pooled law stays near
  // the nominal rate (measured 1.8 %, 1.8 %, 1.4 %; its F reference treats
  // the law's error as one scale, hence a little above 1 % for few
  // replicates). Binomial SD of a 1 % rate over 3000 draws: 0.18 %.
  for (const int k : {2, 3, 5}) {
    const FalseAlarms f = NullFalseAlarms(k, 3000, 100 + k);
    std::printf("%d replicates: false alarms %.4f with their standard errors, %.4f with the pooled law\n", k,
                f.standard_error, f.pooled);
    EXPECT_GT(f.standard_error, 0.2) << k << " replicates";
    EXPECT_LT(f.pooled, 0.025) << k << " replicates";
    EXPECT_GT(f.pooled, 0.004) << k << " replicates";
  }
}

TEST(ErrorModel, ThePooledVarianceRecoversItsLaw) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> unit;
  std::vector<ReplicateGroup> groups;
  for (int c = 0; c < 400; ++c) {
    const double mu = -0.5 - 0.05 * c, sigma = std::hypot(0.04 * mu, 0.2);
    double sum = 0.0, sum2 = 0.0;
    double x[3];
    for (double& xi : x) sum += xi = mu + sigma * unit(rng);
    for (const double xi : x) sum2 += (xi - sum / 3) * (xi - sum / 3);
    groups.push_back({sum / 3, sum2 / 2, 3});
  }
  const PooledVariance p = FitPooledVariance(groups);
  EXPECT_NEAR(p.relative, 0.04, 0.006);
  EXPECT_NEAR(p.floor_uC_per_kg, 0.2, 0.03);
  EXPECT_EQ(p.dof, 800 - 2);
  EXPECT_NEAR(p.SigmaOfMean(-10.0, 4), std::hypot(0.4, 0.2) / 2, 0.05);
  // A pure floor comes back as one constant.
  for (auto& g : groups) g.sample_variance = 0.09;
  const PooledVariance floor_only = FitPooledVariance(groups);
  EXPECT_NEAR(floor_only.floor_uC_per_kg, 0.3, 1e-9);
  EXPECT_EQ(floor_only.relative, 0.0);
  EXPECT_EQ(floor_only.dof, 800 - 1);
  EXPECT_TRUE(std::isnan(PooledVariance{}.GoodnessOfFitPValue(10.0, 8)));  // a law without degrees of freedom
}

TEST(ErrorModel, APooledVarianceNeedsThreeConditions) {
  const std::vector<ReplicateGroup> two = {{-1.0, 0.01, 3}, {-2.0, 0.02, 3}};
  try {
    FitPooledVariance(two);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "a pooled variance needs at least 3 conditions with 2 or more replicates; got 2");
  }
}

}  // namespace
}  // namespace tribo::calibration
