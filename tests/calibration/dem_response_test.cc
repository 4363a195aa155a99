// The coupled-DEM forward model: q/m of the baseline charging model is
// proportional to Delta phi (what LinearResponseModel relies on), the runs
// follow the table's conditions, and responses survive the disk cache exactly.
#include "tribo/calibration/dem_response.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "../apps/simulate_test_support.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/calibration/response_cache.hpp"
#include "tribo/calibration/synthetic_table.hpp"
#include "tribo/calibration/work_function_fit.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

using app::testing::ConfigText;
using app::testing::TempFolder;

ConfigText ChargingBed() { return ConfigText::SmallCalibrationBed(); }

DemBed BedOf(const ConfigText& text, const TempFolder& tmp) {
  app::testing::WriteText(tmp.config(), text.Render());
  const dem::BedConfig c = dem::ReadBedConfig(tmp.config().string());
  DemBed bed;
  bed.simulation = c.simulation;
  bed.insertion = c.insertion;
  bed.mean_sphere_mass_kg = c.mean_sphere_mass_kg;
  bed.settle_time_s = c.settle_time_s;
  bed.sample_interval_s = c.output.sample_interval_s;
  return bed;
}

TEST(DemResponse, ChargePerMassIsProportionalToDeltaPhi) {
  TempFolder tmp;
  const DemBed bed = BedOf(ChargingBed(), tmp);
  const BedCondition condition{0.05, 0.0, 0.0};
  const ChargeSeries at_1 = SimulateChargeSeries(bed, condition, 1.0, 1.0);
  const ChargeSeries at_03 = SimulateChargeSeries(bed, condition, 0.3, 1.0);
  ASSERT_EQ(at_1.time_s.size(), at_03.time_s.size());
  ASSERT_EQ(at_1.time_s.size(), 21u);  // t = 0 and 20 samples of 0.05 s experiment time
  EXPECT_DOUBLE_EQ(at_1.time_s.back(), 1.0);
  EXPECT_LT(at_1.q_per_m_uC_per_kg.back(), -0.01);  // it charges (negatively: Delta phi > 0)
  for (std::size_t k = 0; k < at_1.time_s.size(); ++k) {
    EXPECT_EQ(at_1.time_s[k], at_03.time_s[k]);
    // Rounding apart, exactly 0.3 times: the implicit charge update and the
    // field feedback are linear in the charges and in V_c / delta_c.
    EXPECT_NEAR(at_03.q_per_m_uC_per_kg[k], 0.3 * at_1.q_per_m_uC_per_kg[k],
                1e-9 * std::abs(at_1.q_per_m_uC_per_kg[k]) + 1e-15)
        << "sample " << k;
  }
  const ChargingResponse response = SimulateChargingResponse(bed, condition, 1.0);
  EXPECT_EQ(response.q_per_m_uC_per_kg_per_eV, at_1.q_per_m_uC_per_kg);
}

TEST(DemResponse, ARunReachesATimeThatFallsOnASample) {
  // 0.45 s of experiment time is 2250 steps of 2 us at alpha = 100, the 45th
  // sample; alpha (n dt) rounds to a hair below 0.45 and the run must still
  // cover it (it did not: the fit then failed after simulating).
  TempFolder tmp;
  const DemBed bed = BedOf(ChargingBed(), tmp);
  const ChargingResponse r = SimulateChargingResponse(bed, BedCondition{0.05, 0.0, 0.0}, 0.45);
  EXPECT_TRUE(r.Covers(0.45)) << r.time_s.back();
  EXPECT_NO_THROW(r.At(0.45));
  EXPECT_LE(r.time_s.size(), 47u);  // t = 0 and 45 samples, or one more when alpha n dt < 0.45
  // At 0.45 s: the sample there (interpolated a hair's breadth away from it).
  std::size_t k = 0;
  while (k + 1 < r.time_s.size() && std::abs(r.time_s[k] - 0.45) > 1e-9) ++k;
  EXPECT_NEAR(r.At(0.45), r.q_per_m_uC_per_kg_per_eV[k], 1e-6 * std::abs(r.q_per_m_uC_per_kg_per_eV[k]));
}

TEST(DemResponse, RunsFollowTheCondition) {
  TempFolder tmp;
  const DemBed bed = BedOf(ChargingBed(), tmp);
  const double sphere_g = 1e3 * bed.mean_sphere_mass_kg;
  EXPECT_EQ(SpheresForMass(bed, 100.4 * sphere_g), 100);
  EXPECT_EQ(SpheresForMass(bed, 0.1 * sphere_g), 1);
  const ResponseRun run = PlanResponseRun(bed, BedCondition{0.05, 25.0, 1.2});
  EXPECT_EQ(run.simulation.charging.work_function_difference_eV, 1.0);
  EXPECT_EQ(run.simulation.vibration.frequency_Hz, 25.0);
  EXPECT_DOUBLE_EQ(run.simulation.vibration.amplitude_m, 1.2e-3);
  EXPECT_EQ(run.insertion.count, SpheresForMass(bed, 0.05));
  // A bed that cannot run is named by its condition.
  DemBed broken = bed;
  broken.mean_sphere_mass_kg = 0.0;
  try {
    PlanResponseRun(broken, BedCondition{0.05, 25.0, 0.0});
    ADD_FAILURE() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), "bed of mass_loading_g 0.05, frequency_hz 25: the bed needs a sphere mass > 0, "
                                     "a sample interval > 0 and a settling time >= 0");
  }
}

TEST(DemResponse, LinearityIsCheckedNotAssumed) {
  TempFolder tmp;
  DemBed bed = BedOf(ChargingBed().Set("charging", "electrostatic_forces", "true"), tmp);
  EXPECT_NE(CheckLinearity(bed).find("electrostatic_forces"), std::string::npos);
  EXPECT_THROW(PlanResponseRun(bed, BedCondition{0.05, 0.0, 0.0}), ConfigError);
  bed.simulation.charging.electrostatic_forces = false;
  EXPECT_EQ(CheckLinearity(bed), "");
  bed.simulation.charging.enabled = false;
  EXPECT_NE(CheckLinearity(bed).find("charging.enabled"), std::string::npos);
}

TEST(ResponseCache, StoresExactlyAndMissesOnAnotherKey) {
  TempFolder tmp;
  const ResponseCache cache((tmp.root() / "cache").string());
  const ChargingResponse r{{0.0, 0.1, 0.30000000000000004}, {0.0, -1.0 / 3.0, -std::exp(1.0)}};
  EXPECT_FALSE(cache.Load("key a").has_value());
  cache.Store("key a\nline two", r);
  const auto back = cache.Load("key a\nline two");
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(back->time_s, r.time_s);  // bit for bit
  EXPECT_EQ(back->q_per_m_uC_per_kg_per_eV, r.q_per_m_uC_per_kg_per_eV);
  EXPECT_FALSE(cache.Load("key a\nline 2").has_value());
  // Its data edited (one digit), the file is a miss.
  {
    const std::string path = cache.PathFor("key a\nline two");
    std::string text = app::testing::ReadText(path);
    const auto at = text.find("-0.33333");
    ASSERT_NE(at, std::string::npos) << text;
    text[at + 3] = '4';
    app::testing::WriteText(path, text);
  }
  EXPECT_FALSE(cache.Load("key a\nline two").has_value());
  // A file whose stored key differs (a collision, or edited) is a miss.
  {
    std::ofstream out(cache.PathFor("key b"));
    out << "# key: something else\nexperiment_time_s,q_per_m_uC_per_kg_per_eV\n0,0\n";
  }
  EXPECT_FALSE(cache.Load("key b").has_value());
  // A damaged file too.
  {
    std::ofstream out(cache.PathFor("key c"));
    out << "# key: key c\nexperiment_time_s,q_per_m_uC_per_kg_per_eV\n0,0\n0.1,oops\n";
  }
  EXPECT_FALSE(cache.Load("key c").has_value());
  const ResponseCache none("");
  none.Store("k", r);
  EXPECT_FALSE(none.Load("k").has_value());
}

TEST(SyntheticTable, FitRecoversTheTrueCurveFromSeparateRuns) {
  // The table comes from runs at each humidity's own Delta phi; the fit
  // scales one 1 eV run per mass loading. Without noise they agree to
  // rounding, so the fitted Delta phi is the true one.
  TempFolder tmp;
  const DemBed bed = BedOf(ChargingBed(), tmp);
  const dem::HumidityCurve truth({10.0, 90.0}, {0.8, 0.2});
  SyntheticTableOptions o;
  o.rh_percent = {20.0, 60.0};
  o.mass_loading_g = {0.03, 0.05};
  o.time_s = {0.5, 1.0};
  o.relative_noise = 0.0;
  o.noise_floor_uC_per_kg = 1e-9;  // sigma: the noise is sigma times a normal deviate
  const SyntheticTable made = SynthesizeTable(bed, truth, o, RunGroup::World());
  ASSERT_EQ(made.table.rows.size(), 8u);
  ASSERT_EQ(made.true_work_function_difference_eV.size(), 2u);
  EXPECT_NEAR(made.true_work_function_difference_eV[0], 0.725, 1e-12);
  EXPECT_NEAR(made.true_work_function_difference_eV[1], 0.425, 1e-12);

  std::map<BedCondition, ChargingResponse> responses;
  for (double m : o.mass_loading_g)
    responses[BedCondition{m, 0.0, 0.0}] = SimulateChargingResponse(bed, BedCondition{m, 0.0, 0.0}, 1.0);
  const LinearResponseModel model(responses);
  const auto fits = FitWorkFunctionPerHumidity(made.table, model);
  ASSERT_EQ(fits.size(), 2u);
  EXPECT_NEAR(fits[0].work_function_difference_eV, 0.725, 1e-8);
  EXPECT_NEAR(fits[1].work_function_difference_eV, 0.425, 1e-8);
  // Every reading is predicted to 1e-7 of itself (seen: about 1e-8; the
  // runs at 0.725, 0.425 and 1 eV round differently).
  for (const auto& f : fits)
    for (const auto& r : f.residuals)
      EXPECT_NEAR(r.predicted_uC_per_kg, r.measured_uC_per_kg, 1e-7 * std::abs(r.measured_uC_per_kg))
          << "line " << r.line;

  // Read back from its CSV, the table is the same.
  const ExperimentTable back = ParseExperimentTable(FormatExperimentTable(made.table), "made.csv");
  ASSERT_EQ(back.rows.size(), made.table.rows.size());
  for (std::size_t k = 0; k < back.rows.size(); ++k) {
    EXPECT_EQ(back.rows[k].q_per_m_uC_per_kg, made.table.rows[k].q_per_m_uC_per_kg);
    EXPECT_EQ(back.rows[k].sigma_uC_per_kg, made.table.rows[k].sigma_uC_per_kg);
  }
}

TEST(SyntheticTable, OptionsAreChecked) {
  SyntheticTableOptions o;
  EXPECT_NE(o.Validate(), "");
  o.rh_percent = {30.0};
  o.mass_loading_g = {0.05};
  o.time_s = {1.0};
  EXPECT_EQ(o.Validate(), "");
  o.rh_percent = {130.0};
  EXPECT_EQ(o.Validate(), "every humidity must be in [0, 100] %; got 130");
  o.rh_percent = {30.0};
  o.time_s = {0.0};
  EXPECT_EQ(o.Validate(), "every time must be > 0 s; got 0");
}

}  // namespace
}  // namespace tribo::calibration
