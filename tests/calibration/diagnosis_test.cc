// The diagnosis's statistics, and its fits and verdicts on tables the
// reduced model itself made on the small calibration bed (so the fitting and
// the selection are tested apart from the reduced model's fidelity).
#include "tribo/calibration/diagnosis.hpp"

#include <gtest/gtest.h>

#include <algorithm>

#include <cmath>
#include <random>

#include "../apps/simulate_test_support.hpp"
#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/detail/diagnosis_layout.hpp"
#include "tribo/calibration/detail/diagnosis_weights.hpp"
#include "tribo/calibration/text.hpp"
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

// How a table's readings are made: the times of each series, and the
// sigma quoted as `quoted_sigma_factor` times the true 2 %.
struct Making {
  std::vector<double> times = {0.4, 0.8, 1.2, 1.6, 2.0};
  double quoted_sigma_factor = 1.0;
  int replicates = 1;  // > 1: that many readings per condition, each with its own noise, and no sigma
};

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


  static ExperimentTable Table(const std::vector<std::vector<dem::MechanismSetting>>& mechanisms, unsigned seed,
                               const Making& making = {}) {
    const double rh[] = {20.0, 60.0}, phi[] = {0.8, 0.5};
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> noise(0.0, 1.0);
    ExperimentTable t;
    t.source = "replayed";
    std::string csv = "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,replicate\n";
    int line = 1;
    for (int h = 0; h < 2; ++h)
      for (const double mass : {0.05, 0.1}) {
        const dem::ChargeMechanisms m(dem::MakeSubModels(mechanisms[static_cast<std::size_t>(h)], rh[h]));
        const auto series = model_->SeriesAt(BedCondition{mass, 0.0, 0.0}, std::vector<double>{phi[h]}, m);
        const ChargingResponse r = series.front().AsResponse();
        for (const double time : making.times) {
          const double sigma = 0.02 * std::abs(r.At(time));
          if (making.replicates > 1) {
            for (int k = 0; k < making.replicates; ++k)
              csv += std::to_string(rh[h]) + "," + std::to_string(mass) + "," + std::to_string(time) + "," +
                     RoundTripText(r.At(time) + sigma * noise(rng)) + "," + std::to_string(k) + "\n";
            continue;
          }
          Measurement row;
          row.rh_percent = rh[h];
          row.mass_loading_g = mass;
          row.time_s = time;
          row.sigma_uC_per_kg = making.quoted_sigma_factor * sigma;
          row.q_per_m_uC_per_kg = r.At(time) + sigma * noise(rng);
          row.line = ++line;
          t.rows.push_back(row);
        }
      }
    if (making.replicates > 1) return ParseExperimentTable(csv, "replicates.csv");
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

// A breakdown cap at the lowest field the registry allows (1e4 V/m: q/m
// pinned at the cap from the first readings) hides what only changes how
// fast the bed charges. The diagnosis names a model with the cap, and lists
// the mechanisms that the baseline would show but that, added to the chosen
// model at its fitted values, move the readings by less than a 3-sigma
// change (ListMaskedByChosen). On this bed of 2 s the cap alone at 3e4 V/m
// masks nothing the baseline shows (leakage and wall relaxation at their
// typical 100 s are not shown by it).
TEST_F(DiagnosisOnReplayedTables, ABindingCapListsTheMechanismsThatCouldHideUnderIt) {
  const dem::MechanismSetting cap{"breakdown", {dem::HumidityDependent::Constant(1e4)}};
  const ExperimentTable table = Table({{cap}, {cap}}, 31);
  DiagnosisOptions options;
  options.threads = 1;
  options.held_out = false;
  const DiagnosisReport r = Diagnose(table, *model_, options);
  std::printf("[measured] %s\n", r.headline.c_str());
  for (std::size_t k = 0; k < r.undetectable.size(); ++k)
    std::printf("[measured] could not reveal %s: %s\n", r.undetectable[k].c_str(), r.undetectable_reason[k].c_str());
  for (std::size_t k = 0; k < r.masked.size(); ++k)
    std::printf("[measured] could hide under the cap %s: %s\n", r.masked[k].c_str(), r.masked_reason[k].c_str());
  ASSERT_EQ(r.verdict, Verdict::kExplained) << r.headline;
  const CandidateFit& chosen = r.candidates.at(static_cast<std::size_t>(r.chosen));
  ASSERT_NE(std::find(chosen.mechanisms.begin(), chosen.mechanisms.end(), "breakdown"), chosen.mechanisms.end())
      << r.headline;
  ASSERT_FALSE(r.masked.empty()) << "a cap this binding leaves the rate of charging unseen";
  for (std::size_t k = 0; k < r.masked.size(); ++k) {
    EXPECT_EQ(std::find(r.undetectable.begin(), r.undetectable.end(), r.masked[k]), r.undetectable.end())
        << r.masked[k] << ": masked only where the baseline would show it";
    EXPECT_EQ(std::find(chosen.mechanisms.begin(), chosen.mechanisms.end(), r.masked[k]), chosen.mechanisms.end());
    EXPECT_NE(r.masked_reason[k].find("hide under " + chosen.name), std::string::npos) << r.masked_reason[k];
  }

}

// A null table whose quoted sigma are 1.6 times too small: the baseline
// misfits (chi^2/dof about 2.6) with white residuals. With the scale free
// that reads as the uncertainties, not physics; with --sigma trusted as a
// mismatch (the behaviour before the scale was a nuisance).
TEST_F(DiagnosisOnReplayedTables, SigmaTooSmallReadsAsTheUncertaintiesNotPhysics) {
  Making making;
  making.times = {0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0};
  making.quoted_sigma_factor = 1.0 / 1.6;
  DiagnosisOptions options;
  options.threads = 1;
  options.pairs = false;
  DiagnosisOptions trusted = options;
  trusted.sigma_trusted = true;
  int misfits = 0, blamed_sigma = 0, physics = 0, trusted_mismatch = 0;
  for (unsigned seed = 100; seed < 120; ++seed) {
    const ExperimentTable table = Table({{}, {}}, seed, making);
    const DiagnosisReport r = Diagnose(table, *model_, options);
    if (r.verdict != Verdict::kNoMissingPhysics) ++physics;
    if (r.baseline.p_value < options.significance) {
      ++misfits;
      if (r.sigma_scale.underestimated() && r.headline.find("uncertainties look underestimated") != std::string::npos)
        ++blamed_sigma;
    }
    if (Diagnose(table, *model_, trusted).verdict != Verdict::kNoMissingPhysics) ++trusted_mismatch;
  }
  EXPECT_GE(misfits, 15);
  EXPECT_LE(physics, 1) << "of 20 null tables";
  EXPECT_GE(blamed_sigma, misfits - 1);
  EXPECT_GE(trusted_mismatch, 15);
}

// Missing physics with sigma 1.6 times too small is still named, and the
// report says the sigma look too small.
TEST_F(DiagnosisOnReplayedTables, NamesLeakageWhenItsSigmaAreTooSmall) {
  Making making;
  making.times = {0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0};
  making.quoted_sigma_factor = 1.0 / 1.6;
  DiagnosisOptions options;
  options.threads = 1;
  const DiagnosisReport r = Diagnose(Table({{Leakage(4.0)}, {Leakage(1.0)}}, 21, making), *model_, options);
  ASSERT_EQ(r.verdict, Verdict::kExplained) << r.headline;
  EXPECT_EQ(r.candidates.at(static_cast<std::size_t>(r.chosen)).name, "leakage") << r.headline;
  EXPECT_GT(r.sigma_scale.birge_ratio, 1.2);
}

// One reading 8 sigma off a null table is set aside by row, the verdict is
// given without it, and the report says how it reads with it; --keep-all
// keeps it in and lists it.
TEST_F(DiagnosisOnReplayedTables, ABadReadingIsSetAsideByRowAndTheVerdictGivenWithoutIt) {
  Making making;
  making.times = {0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0};
  DiagnosisOptions options;
  options.threads = 1;
  // Before bad readings were looked for: every reading kept, sigma trusted.
  DiagnosisOptions before = options;
  before.keep_all = true;
  before.sigma_trusted = true;
  int clean = 0, found = 0, alarms_before = 0;
  for (unsigned seed = 200; seed < 210; ++seed) {
    ExperimentTable table = Table({{}, {}}, seed, making);
    const std::size_t row = 7 + seed % 20;
    table.rows[row].q_per_m_uC_per_kg += 8.0 * table.rows[row].sigma_uC_per_kg;
    const DiagnosisReport r = Diagnose(table, *model_, options);
    if (Diagnose(table, *model_, before).verdict != Verdict::kNoMissingPhysics) ++alarms_before;
    if (r.verdict == Verdict::kNoMissingPhysics) ++clean;
    EXPECT_EQ(r.bad_readings.size(), 1u) << seed << ": " << r.headline << " / " << r.bad_readings_note;
    if (r.bad_readings.size() == 1) {
      EXPECT_EQ(r.bad_readings[0].row, row) << seed << " z " << r.bad_readings[0].z;
    }
    if (r.bad_readings.size() == 1 && r.bad_readings[0].row == row) {
      ++found;
      EXPECT_EQ(r.bad_readings[0].line, table.rows[row].line);
      EXPECT_LT(r.bad_readings[0].z, -4.0);  // model - reading, beyond the threshold for 40 readings (3.5)
      EXPECT_FALSE(r.with_every_reading.empty());
      EXPECT_EQ(r.weights.set_aside(), 1u);
      EXPECT_EQ(r.baseline.readings, static_cast<int>(table.rows.size()) - 1);
      const bool listed = std::any_of(r.lines.begin(), r.lines.end(), [&](const std::string& l) {
        return l.find("line " + std::to_string(table.rows[row].line) + " ") != std::string::npos;
      });
      EXPECT_TRUE(listed);
    }
  }
  EXPECT_EQ(found, 10);
  EXPECT_GE(clean, 9);
  EXPECT_GE(alarms_before, 8) << "of 10";
  // --keep-all: listed, not set aside.
  ExperimentTable table = Table({{}, {}}, 200, making);
  table.rows[7].q_per_m_uC_per_kg += 8.0 * table.rows[7].sigma_uC_per_kg;
  options.keep_all = true;
  const DiagnosisReport kept = Diagnose(table, *model_, options);
  EXPECT_TRUE(kept.bad_readings.empty());
  ASSERT_EQ(kept.bad_readings_kept.size(), 1u);
  EXPECT_EQ(kept.bad_readings_kept[0].row, 7u);
  EXPECT_EQ(kept.baseline.readings, static_cast<int>(table.rows.size()));
}

// A null table of 3 replicates per condition without sigma: the standard
// error of 3 readings has 2 degrees of freedom, so weighing by it makes the
// correct model fail often; the pooled variance law keeps the false alarms
// near the nominal rate.
TEST_F(DiagnosisOnReplayedTables, ReplicatesWithoutSigmaRaiseNoFalseAlarmThroughThePooledLaw) {
  Making making;
  making.replicates = 3;
  DiagnosisOptions options;
  options.threads = 1;
  options.pairs = false;
  // Today's weighing before the pooled law: each condition's standard error, taken as exact.
  DiagnosisOptions standard_errors = options;
  standard_errors.pool_replicates = false;
  standard_errors.sigma_trusted = true;
  int alarms = 0, alarms_by_standard_error = 0;
  const int draws = 30;
  for (unsigned seed = 300; seed < 300 + draws; ++seed) {
    const ExperimentTable table = Table({{}, {}}, seed, making);
    ASSERT_EQ(table.rows.size(), 20u);
    ASSERT_EQ(table.rows[0].readings, 3);
    const DiagnosisReport r = Diagnose(table, *model_, options);
    ASSERT_TRUE(r.weights.pooled.has_value());
    if (r.verdict != Verdict::kNoMissingPhysics) ++alarms;
    if (Diagnose(table, *model_, standard_errors).verdict != Verdict::kNoMissingPhysics) ++alarms_by_standard_error;
  }
  EXPECT_LE(alarms, 2) << "of " << draws;
  EXPECT_GE(alarms_by_standard_error, 6) << "of " << draws;
}

// With two packings per bed condition the scatter of the model's q/m over
// them joins each reading's sigma (the laboratory's bed is one packing);
// with one, sigma is the table's.
TEST(DiagnosisPackingScatter, TwoRealizationsAddTheirScatterToSigma) {
  TempFolder tmp;
  ConfigText text = ConfigText::SmallCalibrationBed();
  text.Set("insertion", "z_max_m", "0.014");
  app::testing::WriteText(tmp.config(), text.Render());
  DemBed bed = calibration::BedFromConfig(dem::ReadBedConfig(tmp.config().string()), 1);
  const BedCondition condition{0.05, 0.0, 0.0};
  ReducedChargingModel::Records two, one;
  for (int r = 0; r < 2; ++r) {
    auto record = std::make_shared<dem::ChargeRecord>();
    SimulateChargeSeries(bed, condition, 1.0, 1.0, std::nullopt, {}, record.get());
    two[condition].push_back(record);
    if (r == 0) one[condition].push_back(record);
    bed.insertion.seed += 1;
  }
  const ReducedChargingModel model_two(std::move(two)), model_one(std::move(one));
  ExperimentTable table;
  table.source = "packings";
  for (const double rh : {20.0, 60.0})
    for (const double t : {0.25, 0.5, 0.75, 1.0}) {
      Measurement m;
      m.rh_percent = rh;
      m.mass_loading_g = 0.05;
      m.time_s = t;
      m.q_per_m_uC_per_kg = 0.7 * model_one.Series(condition, 1.0, {}).AsResponse().At(t);
      m.sigma_uC_per_kg = 1e-3 * std::abs(m.q_per_m_uC_per_kg);
      table.rows.push_back(m);
    }
  const detail::Layout L = detail::MakeLayout(table);
  ReadingWeights w1 = detail::WeighReadings(table, {});
  detail::AddPackingScatter(L, model_one, w1);
  EXPECT_TRUE(w1.packing_sigma_uC_per_kg.empty());
  EXPECT_EQ(w1.realizations, 1);
  ReadingWeights w2 = detail::WeighReadings(table, {});
  detail::AddPackingScatter(L, model_two, w2);
  ASSERT_EQ(w2.packing_sigma_uC_per_kg.size(), table.rows.size());
  EXPECT_EQ(w2.realizations, 2);
  int grew = 0;
  for (std::size_t i = 0; i < table.rows.size(); ++i) {
    EXPECT_NEAR(w2.sigma_uC_per_kg[i] * w2.sigma_uC_per_kg[i],
                table.rows[i].sigma_uC_per_kg * table.rows[i].sigma_uC_per_kg +
                    w2.packing_sigma_uC_per_kg[i] * w2.packing_sigma_uC_per_kg[i],
                1e-9 * w2.sigma_uC_per_kg[i] * w2.sigma_uC_per_kg[i]);
    if (w2.packing_sigma_uC_per_kg[i] > table.rows[i].sigma_uC_per_kg) ++grew;
  }
  // Two packings of the small bed differ by more than 0.1 % of q/m at most readings.
  EXPECT_GE(grew, 4);
}

}  // namespace
}  // namespace tribo::calibration