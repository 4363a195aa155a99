// The mechanics candidates of the diagnosis (mechanics_candidates.hpp): the
// grids they plan, and their fit and verdict on tables the coupled DEM made
// on the small calibration bed at mechanics off the grid's nodes (a wall
// restitution that falls with humidity), against a null table with the
// mechanics candidates on.
#include "tribo/calibration/mechanics_candidates.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "../apps/simulate_test_support.hpp"
#include "tribo/calibration/calibration_inputs.hpp"
#include "tribo/calibration/dem_correction.hpp"
#include "tribo/calibration/diagnosis.hpp"
#include "tribo/calibration/progress.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/dem/capillary_bridge.hpp"

namespace tribo::calibration {
namespace {

using app::testing::ConfigText;
using app::testing::TempFolder;

DemBed SmallBed() {
  TempFolder tmp;
  ConfigText text = ConfigText::SmallCalibrationBed();
  text.Set("insertion", "z_max_m", "0.014");
  app::testing::WriteText(tmp.config(), text.Render());
  return BedFromConfig(dem::ReadBedConfig(tmp.config().string()), 1);
}

TEST(MechanicsGrid, PlansTheNodesWithTheConfigsValueAndRunsTheOthers) {
  const DemBed bed = SmallBed();
  const std::map<BedCondition, double> longest = {{BedCondition{0.05, 0.0, 0.0}, 2.0}, {BedCondition{0.1, 0.0, 0.0}, 2.0}};
  std::vector<MechanicsRun> runs;
  const MechanicsGrid g = PlanMechanicsGrid(bed, *FindMechanics("wall_restitution"), {20.0, 60.0}, longest, runs);
  ASSERT_EQ(g.nodes, (std::vector<double>{0.35, 0.5, 0.65, 0.8, 0.9}));
  EXPECT_EQ(g.config_value, 0.8);
  EXPECT_EQ(g.config_node, 3u);
  ASSERT_EQ(runs.size(), 8u);  // 4 nodes besides the config's, 2 conditions
  for (const MechanicsRun& r : runs) {
    EXPECT_NE(r.node, g.config_node);
    EXPECT_EQ(r.bed.simulation.particle_wall.restitution, g.nodes[r.node]);
    EXPECT_EQ(r.bed.simulation.particle_particle.restitution, bed.simulation.particle_particle.restitution);
    EXPECT_EQ(r.bed.insertion.seed, bed.insertion.seed);
    EXPECT_TRUE(std::isnan(r.rh_percent));
  }
  // The capillary onset: a node below each humidity, a bridged run at each.
  runs.clear();
  const MechanicsGrid c = PlanMechanicsGrid(bed, *FindMechanics("capillary_bridges"), {60.0, 20.0, 80.0}, longest, runs);
  EXPECT_EQ(c.nodes, (std::vector<double>{10.0, 40.0, 70.0}));
  EXPECT_EQ(c.rh_percent, (std::vector<double>{20.0, 60.0, 80.0}));
  ASSERT_EQ(runs.size(), 6u);
  for (const MechanicsRun& r : runs) {
    EXPECT_TRUE(r.bed.simulation.capillary.enabled);
    EXPECT_EQ(r.rh_percent, c.rh_percent[r.humidity]);
    EXPECT_EQ(r.node, r.humidity);
    // The asperity height puts the onset at the node's humidity.
    const auto& o = r.bed.simulation.capillary;
    EXPECT_NEAR(dem::CapillaryOnsetHumidity_percent(o.contact_angle_particle_deg * dem::kPi / 180.0,
                                                    o.contact_angle_wall_deg * dem::kPi / 180.0, o),
                c.nodes[r.node], 1e-9);
  }
  EXPECT_THROW(CheckMechanicsKeywords({"wall_restitution", "glue"}, "--mechanics-candidates"), ConfigError);
}

// The small bed's records (the reduced model's baseline), its responses at
// the grid of wall restitutions, and tables of its coupled DEM at other
// restitutions.
class MechanicsOnDemTables : public ::testing::Test {
 protected:
  static constexpr double kMasses[2] = {0.05, 0.1};
  static constexpr double kRh[2] = {20.0, 60.0};
  static constexpr double kPhi[2] = {0.8, 0.5};
  static constexpr double kTime_s = 2.0;

  static void SetUpTestSuite() {
    bed_ = new DemBed(SmallBed());
    ReducedChargingModel::Records records;
    std::map<BedCondition, double> longest;
    config_ = new std::map<BedCondition, ChargingResponse>();
    for (const double mass : kMasses) {
      const BedCondition c{mass, 0.0, 0.0};
      auto record = std::make_shared<dem::ChargeRecord>();
      const ChargeSeries s = SimulateChargeSeries(*bed_, c, 1.0, kTime_s, std::nullopt, {}, record.get());
      records[c].push_back(record);
      (*config_)[c] = ChargingResponse{s.time_s, s.q_per_m_uC_per_kg};
      longest[c] = kTime_s;
    }
    model_ = new ReducedChargingModel(std::move(records));
    std::vector<MechanicsRun> runs;
    grids_ = new std::vector<MechanicsGrid>{
        PlanMechanicsGrid(*bed_, *FindMechanics("wall_restitution"), {kRh[0], kRh[1]}, longest, runs)};
    FillMechanicsGrids(*grids_, runs, [](const MechanicsRun& r) { return SimulateMechanicsRun(r); }, *config_);
  }
  static void TearDownTestSuite() {
    delete grids_;
    delete model_;
    delete config_;
    delete bed_;
  }

  // The coupled DEM at wall restitution e[h] per humidity (1 eV, scaled by
  // Delta phi there), read with 2 % noise.
  static ExperimentTable Table(const double (&restitution)[2], unsigned seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> noise(0.0, 1.0);
    ExperimentTable t;
    t.source = "dem";
    int line = 1;
    for (int h = 0; h < 2; ++h)
      for (const double mass : kMasses) {
        DemBed bed = *bed_;
        bed.simulation.particle_wall.restitution = restitution[h];
        const ChargeSeries s = SimulateChargeSeries(bed, BedCondition{mass, 0.0, 0.0}, 1.0, kTime_s, std::nullopt, {});
        const ChargingResponse r{s.time_s, s.q_per_m_uC_per_kg};
        for (const double time : {0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0}) {
          Measurement row;
          row.rh_percent = kRh[h];
          row.mass_loading_g = mass;
          row.time_s = time;
          const double q = kPhi[h] * r.At(time);
          row.sigma_uC_per_kg = 0.02 * std::abs(q);
          row.q_per_m_uC_per_kg = q + row.sigma_uC_per_kg * noise(rng);
          row.line = ++line;
          t.rows.push_back(row);
        }
      }
    return t;
  }

  static DemBed* bed_;
  static ReducedChargingModel* model_;
  static std::map<BedCondition, ChargingResponse>* config_;
  static std::vector<MechanicsGrid>* grids_;
};

DemBed* MechanicsOnDemTables::bed_ = nullptr;
ReducedChargingModel* MechanicsOnDemTables::model_ = nullptr;
std::map<BedCondition, ChargingResponse>* MechanicsOnDemTables::config_ = nullptr;
std::vector<MechanicsGrid>* MechanicsOnDemTables::grids_ = nullptr;

TEST_F(MechanicsOnDemTables, ARestitutionFallingWithHumidityIsNamedAsMechanicsWithinTwoErrors) {
  const double truth[2] = {0.75, 0.45};  // neither on the grid
  const ExperimentTable table = Table(truth, 3);
  DiagnosisOptions options;
  options.threads = 1;
  options.mechanics = *grids_;
  const DiagnosisReport r = Diagnose(table, *model_, options);
  std::printf("[measured] %s\n", r.headline.c_str());
  for (const auto& k : r.candidates)
    std::printf("[measured]   %s: chi2 %.2f (baseline %.2f), F p %.2g, AICc %.2f (baseline %.2f)\n", k.name.c_str(), k.chi2,
                r.baseline.chi2, k.f_p_value, k.aicc, r.baseline.aicc);
  ASSERT_EQ(r.verdict, Verdict::kExplained) << r.headline;
  const CandidateFit& c = r.candidates.at(static_cast<std::size_t>(r.chosen));
  EXPECT_EQ(c.name, "wall_restitution") << r.headline;
  EXPECT_EQ(c.kind, "mechanics");
  EXPECT_NE(r.headline.find("the bed's mechanics"), std::string::npos) << r.headline;
  ASSERT_EQ(c.parameters.size(), 2u);
  for (std::size_t h = 0; h < 2; ++h) {
    const FittedParameter& p = c.parameters[h];
    std::printf("[measured] wall restitution at RH %.0f %%: %.4f +- %.4f (2-SE range %.4f to %.4f), truth %.2f\n",
                p.rh_percent, p.value, p.standard_error, p.range_2se_lower, p.range_2se_upper, truth[h]);
    // The truth lies in the two-SE range of the chi^2 profile (the grid's
    // scatter in sigma). It is asymmetric where q/m is not linear in the
    // restitution; +- 2 SE from the curvature at the optimum alone missed
    // RH 20 % (0.691 +- 0.026 against 0.75).
    ASSERT_TRUE(std::isfinite(p.standard_error)) << p.value;
    ASSERT_FALSE(p.range_open_lower || p.range_open_upper) << p.value;
    EXPECT_LE(p.range_2se_lower, truth[h]);
    EXPECT_GE(p.range_2se_upper, truth[h]);
  }
  EXPECT_LT(c.held_out_rms_sigma, r.baseline.held_out_rms_sigma);
  EXPECT_NE(r.reasoning.find("restitution"), std::string::npos) << r.reasoning;

  // The fidelity check at the fit: the coupled DEM at the fitted
  // restitutions (and Delta phi) against the grid's interpolation there,
  // judged against the grid's own trajectory noise.
  CalibrationInputs in;
  in.table = table;
  in.bed = *bed_;
  NoProgress quiet;
  DemCorrectionOptions dem;  // no cache: every run is made
  const DemCorrection check = CorrectByDem(in, *model_, r, options, quiet, dem);
  ASSERT_EQ(check.after.readings.size(), table.rows.size());
  ASSERT_EQ(c.grid_scatter_uC_per_kg.size(), table.rows.size());
  std::printf("[measured] fidelity at the fit: %.3f sigma RMS, the grid's noise predicts %.3f\n",
              check.after.rms_sigma, check.expected_rms_sigma);
  EXPECT_GT(check.expected_rms_sigma, 0.0);
  EXPECT_FALSE(check.after.flagged) << check.after.rms_sigma << " against " << check.expected_rms_sigma;
  EXPECT_LE(check.after.rms_sigma, std::max(check.after.threshold_rms_sigma, 2.0 * check.expected_rms_sigma));
  EXPECT_EQ(check.corrected.parameters[0].value, c.parameters[0].value);  // nothing corrected
  ASSERT_FALSE(check.lines.empty());
  EXPECT_NE(check.lines.back().find("interpolation of its grid"), std::string::npos) << check.lines.back();
  // The DEM at the fit, as a model of the table: as good as the fit is.
  double chi2 = 0.0;
  for (std::size_t i = 0; i < table.rows.size(); ++i) {
    const double d = (check.after.readings[i].dem_uC_per_kg - table.rows[i].q_per_m_uC_per_kg) /
                     table.rows[i].sigma_uC_per_kg;
    chi2 += d * d;
  }
  std::printf("[measured] the coupled DEM at the fit against the table: chi2 %.1f (the fit's %.1f, baseline %.1f)\n",
              chi2, c.chi2, r.baseline.chi2);
  EXPECT_LT(chi2, r.baseline.chi2);
}

TEST_F(MechanicsOnDemTables, TheConfigsMechanicsStayCleanWithTheMechanicsCandidatesOn) {
  const double truth[2] = {0.8, 0.8};  // the config's
  int alarms = 0;
  for (unsigned seed = 1; seed <= 5; ++seed) {
    DiagnosisOptions options;
    options.threads = 1;
    options.mechanics = *grids_;
    options.held_out = false;
    const DiagnosisReport r = Diagnose(Table(truth, 100 + seed), *model_, options);
    if (r.verdict != Verdict::kNoMissingPhysics) ++alarms;
    std::printf("[measured] null draw %u: %s\n", seed, r.headline.c_str());
  }
  EXPECT_LE(alarms, 1);
}

}  // namespace
}  // namespace tribo::calibration
