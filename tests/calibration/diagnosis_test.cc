// The diagnosis's statistics, and its fits and verdicts on tables the
// reduced model itself made on the small calibration bed (so the fitting and
// the selection are tested apart from the reduced model's fidelity).
#include "tribo/calibration/diagnosis.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "../apps/simulate_test_support.hpp"
#include "tribo/calibration/dem_response.hpp"
#include "tribo/dem/bed_config.hpp"

namespace tribo::calibration {
namespace {

using app::testing::ConfigText;
using app::testing::TempFolder;

TEST(ChiSquareSurvival, MatchesTabulatedQuantiles) {
  // The 95 % quantiles of chi^2 with 1, 10 and 70 degrees of freedom.
  EXPECT_NEAR(ChiSquareSurvival(3.841459, 1.0), 0.05, 1e-6);
  EXPECT_NEAR(ChiSquareSurvival(18.307038, 10.0), 0.05, 1e-6);
  EXPECT_NEAR(ChiSquareSurvival(90.531225, 70.0), 0.05, 1e-6);
  // The 99.9 % quantile with 2: exp(-x/2) exactly.
  EXPECT_NEAR(ChiSquareSurvival(13.815511, 2.0), 1e-3, 1e-9);
  EXPECT_DOUBLE_EQ(ChiSquareSurvival(0.0, 5.0), 1.0);
  EXPECT_DOUBLE_EQ(ChiSquareSurvival(3.0, 0.0), 1.0);
  EXPECT_LT(ChiSquareSurvival(1e4, 10.0), 1e-300);
}

// Records of the small bed at two mass loadings, and a table the reduced
// model makes from them with `mechanisms` per humidity, plus 2 % noise.
class DiagnosisOnReplayedTables : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    TempFolder tmp;
    ConfigText text = ConfigText::SmallCalibrationBed();
    text.Set("insertion", "z_max_m", "0.014");
    app::testing::WriteText(tmp.config(), text.Render());
    const DemBed bed = calibration::BedFromConfig(dem::ReadBedConfig(tmp.config().string()), 1);
    ReducedChargingModel::Records records;
    for (const double mass : {0.05, 0.1}) {
      auto record = std::make_shared<dem::ChargeRecord>();
      SimulateChargeSeries(bed, BedCondition{mass, 0.0, 0.0}, 1.0, 2.0, std::nullopt, {}, record.get());
      records[BedCondition{mass, 0.0, 0.0}].push_back(record);
    }
    model_ = new ReducedChargingModel(std::move(records));
  }
  static void TearDownTestSuite() { delete model_; }

  static ExperimentTable Table(const std::vector<std::vector<dem::MechanismSetting>>& mechanisms, unsigned seed) {
    const double rh[] = {20.0, 60.0}, phi[] = {0.8, 0.5};
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> noise(0.0, 1.0);
    ExperimentTable t;
    t.source = "replayed";
    int line = 1;
    for (int h = 0; h < 2; ++h)
      for (const double mass : {0.05, 0.1}) {
        const dem::ChargeMechanisms m(dem::MakeSubModels(mechanisms[static_cast<std::size_t>(h)], rh[h]));
        const auto series = model_->SeriesAt(BedCondition{mass, 0.0, 0.0}, std::vector<double>{phi[h]}, m);
        const ChargingResponse r = series.front().AsResponse();
        for (const double time : {0.4, 0.8, 1.2, 1.6, 2.0}) {
          Measurement row;
          row.rh_percent = rh[h];
          row.mass_loading_g = mass;
          row.time_s = time;
          row.sigma_uC_per_kg = 0.02 * std::abs(r.At(time));
          row.q_per_m_uC_per_kg = r.At(time) + row.sigma_uC_per_kg * noise(rng);
          row.line = ++line;
          t.rows.push_back(row);
        }
      }
    return t;
  }

  static dem::MechanismSetting Leakage(double tau_s) {
    return {"leakage", {dem::HumidityDependent::Constant(tau_s)}};
  }

  static ReducedChargingModel* model_;
};

ReducedChargingModel* DiagnosisOnReplayedTables::model_ = nullptr;

TEST_F(DiagnosisOnReplayedTables, NamesLeakageAndRecoversItsTimeConstants) {
  const double tau[] = {4.0, 1.0};
  const ExperimentTable table = Table({{Leakage(tau[0])}, {Leakage(tau[1])}}, 11);
  DiagnosisOptions options;
  options.threads = 1;
  const DiagnosisReport r = Diagnose(table, *model_, options);
  ASSERT_EQ(r.verdict, Verdict::kExplained) << r.headline;
  const CandidateFit& c = r.candidates.at(static_cast<std::size_t>(r.chosen));
  EXPECT_EQ(c.name, "leakage") << r.headline;
  EXPECT_LT(c.reduced_chi2(), 1.6);
  EXPECT_GT(r.baseline.reduced_chi2(), 3.0);
  EXPECT_LT(c.held_out_rms_sigma, r.baseline.held_out_rms_sigma);
  ASSERT_EQ(c.parameters.size(), 2u);
  for (std::size_t h = 0; h < 2; ++h) {
    const FittedParameter& p = c.parameters[h];
    EXPECT_EQ(p.name, "time_constant_s");
    ASSERT_FALSE(p.at_bound);
    EXPECT_LE(std::abs(std::log10(p.value / tau[h])), 2.0 * p.log10_standard_error) << p.value;
    // The chosen model's two-SE range from the chi^2 profile holds the value and the truth.
    ASSERT_TRUE(std::isfinite(p.range_2se_lower) && std::isfinite(p.range_2se_upper));
    EXPECT_LT(p.range_2se_lower, p.value);
    EXPECT_GT(p.range_2se_upper, p.value);
    EXPECT_LE(p.range_2se_lower, tau[h]);
    EXPECT_GE(p.range_2se_upper, tau[h]);
  }
  for (const double phi : {0.8, 0.5}) {
    const std::size_t h = phi == 0.8 ? 0 : 1;
    EXPECT_LE(std::abs(c.delta_phi_eV[h] - phi), 2.0 * c.delta_phi_se_eV[h]) << c.delta_phi_eV[h];
  }
  EXPECT_FALSE(r.lines.empty());
  EXPECT_NE(r.reasoning.find("leaks"), std::string::npos) << r.reasoning;
}

TEST_F(DiagnosisOnReplayedTables, AddsNothingToABaselineTable) {
  const ExperimentTable table = Table({{}, {}}, 12);
  DiagnosisOptions options;
  options.threads = 1;
  const DiagnosisReport r = Diagnose(table, *model_, options);
  EXPECT_EQ(r.verdict, Verdict::kNoMissingPhysics) << r.headline;
  EXPECT_EQ(r.chosen, -1);
  EXPECT_GE(r.baseline.p_value, 0.01);
  EXPECT_TRUE(r.location.empty()) << r.location;
}

TEST_F(DiagnosisOnReplayedTables, SaysNotExplainedWhenNoMechanismFits) {
  // Readings that fall to zero after rising, at one humidity only: a shape
  // none of the mechanisms makes.
  ExperimentTable table = Table({{}, {}}, 13);
  for (auto& row : table.rows)
    if (row.rh_percent == 60.0 && row.time_s >= 1.6) row.q_per_m_uC_per_kg *= -0.5;
  DiagnosisOptions options;
  options.threads = 1;
  const DiagnosisReport r = Diagnose(table, *model_, options);
  EXPECT_EQ(r.verdict, Verdict::kNotExplained) << r.headline;
  EXPECT_EQ(r.chosen, -1);
  EXPECT_NE(r.headline.find("not explained by the library"), std::string::npos);
  EXPECT_FALSE(r.location.empty());
}

}  // namespace
}  // namespace tribo::calibration
