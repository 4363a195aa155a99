// The reduced forward model against the coupled DEM on the small calibration
// bed: the baseline replay reproduces the DEM to rounding; each mechanism
// replayed on the baseline's record against a DEM run with it switched on.
#include "tribo/calibration/reduced_kinetics.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "../apps/simulate_test_support.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/calibration/dem_response.hpp"
#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

using app::testing::ConfigText;
using app::testing::TempFolder;

constexpr double kTime_s = 2.0;      // experiment time
constexpr double kDeltaPhi_eV = 0.8;

// The small calibration bed, with one [charging] key set when given.
DemBed SmallBed(const TempFolder& tmp, const char* charging_key = nullptr, const char* value = nullptr) {
  ConfigText text = ConfigText::SmallCalibrationBed();
  text.Set("insertion", "z_max_m", "0.014");
  if (charging_key) text.Set("charging", charging_key, value);
  app::testing::WriteText(tmp.config(), text.Render());
  return calibration::BedFromConfig(dem::ReadBedConfig(tmp.config().string()), 1);
}

dem::ChargeRecord RecordOf(const DemBed& bed, double mass_g) {
  dem::ChargeRecord record;
  SimulateChargeSeries(bed, BedCondition{mass_g, 0.0, 0.0}, 1.0, kTime_s, std::nullopt, {}, &record);
  return record;
}

TEST(ReducedKinetics, TheBaselineReplayIsTheDem) {
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp);
  const BedCondition condition{0.05, 0.0, 0.0};
  dem::ChargeRecord record;
  const ChargeSeries dem_1 = SimulateChargeSeries(bed, condition, 1.0, kTime_s, std::nullopt, {}, &record);
  ASSERT_EQ(record.Validate(), "");
  EXPECT_GT(record.events(), 20u);
  ASSERT_EQ(record.samples(), dem_1.time_s.size());
  const ChargeSeries dem_08 = SimulateChargeSeries(bed, condition, kDeltaPhi_eV, kTime_s);
  const ReplayedSeries replay = ReplayCharging(record, kDeltaPhi_eV, dem::ChargeMechanisms{});
  ASSERT_EQ(replay.time_s, dem_08.time_s);
  for (std::size_t k = 0; k < replay.time_s.size(); ++k)
    // Tolerance 1e-6 of |q/m|: the layer correction's single-precision
    // layer fields and running layer sums leave about 1e-8 (measured 7e-9).
    EXPECT_NEAR(replay.q_per_m_uC_per_kg[k], dem_08.q_per_m_uC_per_kg[k], 1e-6 * std::abs(dem_08.q_per_m_uC_per_kg[k]) + 1e-15)
        << "sample " << k;
}

// The coupled DEM of `condition` at kDeltaPhi_eV with `setting` on (at RH 40 %).
ChargeSeries DemWith(const DemBed& base, const BedCondition& condition, const dem::MechanismSetting& setting) {
  DemBed with = base;
  with.mechanisms = {setting};
  return SimulateChargeSeries(with, condition, kDeltaPhi_eV, kTime_s, 40.0);
}

dem::ChargeMechanisms MechanismsOf(const dem::MechanismSetting& setting) {
  return dem::ChargeMechanisms(dem::MakeSubModels(std::vector{setting}, 40.0));
}

// The largest |reduced - DEM| over the samples relative to the DEM's largest
// |q/m|, printed with `what`.
double WorstOverPlateau(const ChargeSeries& dem, const ReplayedSeries& reduced, const std::string& what) {
  double worst = 0.0, plateau = 0.0;
  for (std::size_t k = 0; k < dem.time_s.size(); ++k) {
    worst = std::max(worst, std::abs(reduced.q_per_m_uC_per_kg[k] - dem.q_per_m_uC_per_kg[k]));
    plateau = std::max(plateau, std::abs(dem.q_per_m_uC_per_kg[k]));
  }
  std::printf("%s: DEM %.5f, reduced %.5f uC/kg at %.1f s; worst difference %.2e of |q/m|max\n", what.c_str(),
              dem.q_per_m_uC_per_kg.back(), reduced.q_per_m_uC_per_kg.back(), dem.time_s.back(), worst / plateau);
  return worst / plateau;
}

// The same for a replay on `record` of the bed with `setting` on.
double MechanismMismatch(const DemBed& base, const dem::ChargeRecord& record, double mass_g,
                         const dem::MechanismSetting& setting) {
  const ChargeSeries dem = DemWith(base, BedCondition{mass_g, 0.0, 0.0}, setting);
  return WorstOverPlateau(dem, ReplayCharging(record, kDeltaPhi_eV, MechanismsOf(setting)),
                          setting.keyword + " at " + std::to_string(mass_g) + " g");
}

dem::MechanismSetting Setting(const std::string& keyword, std::vector<double> values) {
  dem::MechanismSetting s{keyword, {}};
  for (const double v : values) s.parameters.push_back(dem::HumidityDependent::Constant(v));
  return s;
}

TEST(ReducedKinetics, EveryMechanismReplaysWithinThreePercentOfTheDem) {
  // Tolerance 3 % of the plateau (issue 14) at a moderate setting of each.
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp);
  for (const double mass : {0.05, 0.1}) {
    const dem::ChargeRecord record = RecordOf(bed, mass);
    for (const auto& s : {Setting("leakage", {1.0}), Setting("wall_relaxation", {0.5}), Setting("breakdown", {2e4}),
                          Setting("initial_charge", {-0.1, 0.3, 1.0}), Setting("wall_adhesion", {0.0}),
                          Setting("new_area_only", {}), Setting("rough_contact", {1.5, 1e-6}),
                          Setting("wall_contamination", {0.5, 300.0})})
      EXPECT_LT(MechanismMismatch(bed, record, mass, s), 0.03) << s.keyword << " at " << mass << " g";
  }
}

TEST(ReducedKinetics, WithoutTheParticleFieldAnInitialChargeActsOnNoContact) {
  // With charging.particle_field = false the DEM lets no sphere's charge act
  // on a contact, an initial charge's neither; the record's layer fields are
  // then zero, and the replay of an initial charge as large as the bed's own
  // charge follows the DEM as the baseline does (tolerance 1 % of |q/m|max;
  // with the layer fields of the particles recorded anyway, the replay added
  // the initial charge's field that the DEM never sees).
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp, "particle_field", "false");
  const dem::ChargeRecord record = RecordOf(bed, 0.1);
  for (const float f : record.layer_field_V_per_m_per_C_per_kg) ASSERT_EQ(f, 0.0f);
  EXPECT_LT(MechanismMismatch(bed, record, 0.1, Setting("initial_charge", {-3.0, 0.5, 1.0})), 0.01);
}

TEST(ReducedKinetics, TheRelaxationRecordReplaysAnInitialChargeAsTheDem) {
  // The charge dynamics is linear in Delta phi and the initial charge (with
  // the field summed directly at every commit: the fast fields' refreshes
  // follow the charge and are not), so a uniform initial charge (no spread)
  // replayed on the record of its own relaxation, plus the baseline replay,
  // is the DEM to rounding (tolerance 1e-6 of |q/m|max, as the baseline's);
  // with a spread between spheres, which that record does not hold, within
  // 1 %. The same charge, as large as the bed's own, on the charge record
  // alone is printed for comparison.
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp, "direct_contact_field", "true");
  const BedCondition condition{0.1, 0.0, 0.0};
  auto record = std::make_shared<dem::ChargeRecord>(), relaxation = std::make_shared<dem::ChargeRecord>();
  SimulateChargeSeries(bed, condition, 1.0, kTime_s, std::nullopt, {}, record.get());
  SimulateRelaxationRecord(bed, condition, kTime_s, {}, relaxation.get());
  ASSERT_EQ(relaxation->Validate(), "");
  EXPECT_EQ(relaxation->work_function_difference_eV, 0.0);
  EXPECT_NE(relaxation->initial_charge_C, 0.0);
  const ReducedChargingModel with({{condition, {record}}}, {{condition, {relaxation}}});
  const ReducedChargingModel without({{condition, {record}}});
  const auto uniform = Setting("initial_charge", {-3.0, 0.0, 1.0}), spread = Setting("initial_charge", {-3.0, 0.5, 1.0});
  const ChargeSeries dem_uniform = DemWith(bed, condition, uniform), dem_spread = DemWith(bed, condition, spread);
  EXPECT_LT(WorstOverPlateau(dem_uniform, with.Series(condition, kDeltaPhi_eV, MechanismsOf(uniform)),
                             "uniform, relaxation record"),
            1e-6);
  EXPECT_LT(WorstOverPlateau(dem_spread, with.Series(condition, kDeltaPhi_eV, MechanismsOf(spread)),
                             "spread 0.5, relaxation record"),
            0.01);
  WorstOverPlateau(dem_uniform, without.Series(condition, kDeltaPhi_eV, MechanismsOf(uniform)),
                   "uniform, charge record alone");
  // That record replays Delta phi = 0 alone, and is refused as the relaxation of other mechanics.
  EXPECT_THROW(ReplayCharging(*relaxation, 0.5, dem::ChargeMechanisms{}), InputError);
  EXPECT_THROW(ReducedChargingModel({{condition, {record}}}, {{condition, {record}}}), InputError);
  auto other = std::make_shared<const dem::ChargeRecord>(RecordOf(bed, 0.05));
  EXPECT_THROW(ReducedChargingModel({{condition, {other}}}, {{condition, {relaxation}}}), InputError);
}

TEST(ReducedKinetics, SeveralDeltaPhiAtOnceEqualOneReplayEach) {
  // SeriesAt's superposition (1 eV without the initial charge plus 0 eV with
  // it) against a replay at each Delta phi; tolerance 1e-9 of |q/m| (rounding).
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp);
  auto record = std::make_shared<const dem::ChargeRecord>(RecordOf(bed, 0.05));
  const ReducedChargingModel model({{BedCondition{0.05, 0.0, 0.0}, {record}}});
  const std::vector<double> phis = {0.2, 0.8, 1.3};
  for (const auto& settings : std::vector<std::vector<dem::MechanismSetting>>{
           {Setting("leakage", {3.0})},
           {Setting("initial_charge", {-0.2, 0.5, 3.0}), Setting("wall_adhesion", {0.0}), Setting("leakage", {3.0})},
           {Setting("breakdown", {2e4}), Setting("wall_contamination", {0.5, 300.0})}}) {
    const dem::ChargeMechanisms mechanisms(dem::MakeSubModels(settings, 40.0));
    const auto at_once = model.SeriesAt(BedCondition{0.05, 0.0, 0.0}, phis, mechanisms);
    ASSERT_EQ(at_once.size(), phis.size());
    for (std::size_t k = 0; k < phis.size(); ++k) {
      const ReplayedSeries one = ReplayCharging(*record, phis[k], mechanisms);
      ASSERT_EQ(one.time_s, at_once[k].time_s);
      for (std::size_t s = 0; s < one.time_s.size(); ++s)
        EXPECT_NEAR(at_once[k].q_per_m_uC_per_kg[s], one.q_per_m_uC_per_kg[s], 1e-9 * std::abs(one.q_per_m_uC_per_kg[s]) + 1e-15)
            << settings[0].keyword << ", Delta phi " << phis[k] << ", sample " << s;
    }
  }
}

TEST(ReducedKinetics, LanesWithTheirOwnMechanismsGiveEachItsOwnReplay) {
  // ReplayLanes runs replays of different mechanisms side by side (a search's
  // points and a Jacobian's columns in one pass over the record): each lane
  // against its own replay, bit for bit (the same arithmetic per lane), with
  // the touching spheres' charges; ten lanes run in passes of 8. A cap in
  // some lanes and not in others is refused (the capped replay's fields differ).
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp);
  const dem::ChargeRecord record = RecordOf(bed, 0.05);
  const std::vector<std::vector<dem::MechanismSetting>> linear_settings = {
      {},
      {Setting("leakage", {3.0})},
      {Setting("leakage", {0.7}), Setting("wall_relaxation", {0.5})},
      {Setting("rough_contact", {1.5, 1e-6})},
      {Setting("new_area_only", {})},
      {Setting("wall_contamination", {0.5, 300.0})},
      {Setting("wall_contamination", {0.2, 50.0}), Setting("rough_contact", {0.8, 1e-6})},
      {Setting("initial_charge", {-0.2, 0.5, 3.0}), Setting("wall_adhesion", {0.05})},
      {Setting("wall_adhesion", {0.3})},
      {Setting("leakage", {10.0}), Setting("initial_charge", {0.4, 0.0, 3.0})}};
  std::vector<dem::ChargeMechanisms> mechanisms;
  for (const auto& settings : linear_settings) mechanisms.emplace_back(dem::MakeSubModels(settings, 40.0));
  std::vector<ReplayLane> lanes;
  for (std::size_t k = 0; k < mechanisms.size(); ++k) lanes.push_back({0.3 + 0.1 * k, &mechanisms[k], 0.5 + 0.2 * k});
  const std::vector<ReplayedSeries> side_by_side = ReplayLanes(record, lanes, true);
  ASSERT_EQ(side_by_side.size(), lanes.size());
  for (std::size_t k = 0; k < lanes.size(); ++k) {
    const ReplayedSeries alone =
        ReplayBatch(record, std::span(&lanes[k].work_function_difference_eV, 1), mechanisms[k], true,
                    std::span(&lanes[k].initial_scale, 1))
            .front();
    EXPECT_EQ(side_by_side[k].q_per_m_uC_per_kg, alone.q_per_m_uC_per_kg) << "lane " << k;
    EXPECT_EQ(side_by_side[k].touching_charge_C, alone.touching_charge_C) << "lane " << k;
    EXPECT_EQ(side_by_side[k].ledger.leaked_C, alone.ledger.leaked_C) << "lane " << k;
    EXPECT_EQ(side_by_side[k].ledger.wall_relaxed_C, alone.ledger.wall_relaxed_C) << "lane " << k;
    EXPECT_EQ(side_by_side[k].ledger.initial_C, alone.ledger.initial_C) << "lane " << k;
  }
  // The lanes differ (the test would pass on ten copies of one replay otherwise).
  EXPECT_NE(side_by_side[1].q_per_m_uC_per_kg.back() / 0.4, side_by_side[0].q_per_m_uC_per_kg.back() / 0.3);
  EXPECT_NE(side_by_side[3].q_per_m_uC_per_kg.back() / 0.6, side_by_side[0].q_per_m_uC_per_kg.back() / 0.3);

  // Capped lanes: two caps, and a cap with leakage.
  const dem::ChargeMechanisms cap_a(dem::MakeSubModels(std::vector{Setting("breakdown", {2e4})}, 40.0));
  const dem::ChargeMechanisms cap_b(
      dem::MakeSubModels(std::vector{Setting("breakdown", {5e4}), Setting("leakage", {2.0})}, 40.0));
  const std::vector<ReplayLane> capped = {{0.8, &cap_a, 1.0}, {0.8, &cap_b, 1.0}, {1.4, &cap_a, 1.0}};
  const std::vector<ReplayedSeries> capped_side_by_side = ReplayLanes(record, capped);
  for (std::size_t k = 0; k < capped.size(); ++k) {
    const ReplayedSeries alone = ReplayCharging(record, capped[k].work_function_difference_eV, *capped[k].mechanisms);
    ASSERT_NE(alone.ledger.discharged_C, 0.0);
    EXPECT_EQ(capped_side_by_side[k].q_per_m_uC_per_kg, alone.q_per_m_uC_per_kg) << "capped lane " << k;
    EXPECT_EQ(capped_side_by_side[k].ledger.discharged_C, alone.ledger.discharged_C) << "capped lane " << k;
  }
  const std::vector<ReplayLane> mixed = {{0.8, &cap_a, 1.0}, {0.8, &mechanisms[1], 1.0}};
  EXPECT_THROW(ReplayLanes(record, mixed), InputError);
}

TEST(ReducedKinetics, SeveralMechanismsAtOnceEqualSeriesAtEach) {
  // SeriesAtMany (the diagnosis's path: every point of a search on one
  // condition side by side) against SeriesAt per request, with the record of
  // an initial charge's relaxation and without, for linear, capped and
  // cap-table requests together; bit for bit.
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp);
  const BedCondition condition{0.05, 0.0, 0.0};
  auto record = std::make_shared<dem::ChargeRecord>(), relaxation = std::make_shared<dem::ChargeRecord>();
  SimulateChargeSeries(bed, condition, 1.0, kTime_s, std::nullopt, {}, record.get());
  SimulateRelaxationRecord(bed, condition, kTime_s, {}, relaxation.get());
  const ReducedChargingModel with({{condition, {record}}}, {{condition, {relaxation}}});
  const ReducedChargingModel without({{condition, {record}}});
  const std::vector<std::vector<dem::MechanismSetting>> settings = {
      {Setting("leakage", {3.0})},
      {Setting("initial_charge", {-0.2, 0.5, 3.0}), Setting("wall_adhesion", {0.05})},
      {Setting("breakdown", {2e4})},
      {Setting("breakdown", {3e4}), Setting("wall_relaxation", {1.0})},
      {Setting("leakage", {0.5}), Setting("initial_charge", {0.3, 0.0, 3.0})},
      {Setting("breakdown", {4e4}), Setting("leakage", {1.0})}};
  std::vector<dem::ChargeMechanisms> mechanisms;
  for (const auto& s : settings) mechanisms.emplace_back(dem::MakeSubModels(s, 40.0));
  const std::vector<std::vector<double>> phis = {{0.5}, {0.2, 0.9}, {0.7}, {0.6, 1.1}, {1.0}, {0.8}};
  std::vector<ReducedChargingModel::SeriesRequest> requests;
  for (std::size_t q = 0; q < settings.size(); ++q) requests.push_back({phis[q], &mechanisms[q]});
  for (const ReducedChargingModel* model : {&with, &without}) {
    const auto at_once = model->SeriesAtMany(condition, requests);
    ASSERT_EQ(at_once.size(), requests.size());
    for (std::size_t q = 0; q < requests.size(); ++q) {
      const auto each = model->SeriesAt(condition, phis[q], mechanisms[q]);
      ASSERT_EQ(at_once[q].size(), phis[q].size());
      for (std::size_t k = 0; k < phis[q].size(); ++k) {
        EXPECT_EQ(at_once[q][k].q_per_m_uC_per_kg, each[k].q_per_m_uC_per_kg) << "request " << q << ", Delta phi " << k;
        EXPECT_EQ(at_once[q][k].ledger.leaked_C, each[k].ledger.leaked_C) << "request " << q;
      }
    }
  }
}

TEST(ReducedKinetics, MoreThanEightReplaysRunInPassesOfEight) {
  // ReplayBatch runs up to 8 replays side by side in one pass over the
  // record (a compile-time width) and more in passes of 8: eleven Delta phi
  // with the breakdown cap (nonlinear, so a replay each) and an initial
  // charge above the cap, scaled per replay, against one replay each (tolerance 1e-12 of
  // |q/m|: the same arithmetic in another order of the replays).
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp);
  const dem::ChargeRecord record = RecordOf(bed, 0.05);
  const std::vector<dem::MechanismSetting> settings = {Setting("breakdown", {2e4}),
                                                        Setting("initial_charge", {-3.0, 0.5, 3.0})};
  const dem::ChargeMechanisms mechanisms(dem::MakeSubModels(settings, 40.0));
  std::vector<double> phis, scales;
  for (int k = 0; k < 11; ++k) {
    phis.push_back(0.1 + 0.15 * k);
    scales.push_back(0.5 + 0.1 * k);
  }
  const std::vector<ReplayedSeries> batch = ReplayBatch(record, phis, mechanisms, false, scales);
  ASSERT_EQ(batch.size(), phis.size());
  for (std::size_t k = 0; k < phis.size(); ++k) {
    const ReplayedSeries one = ReplayBatch(record, std::span(&phis[k], 1), mechanisms, false, std::span(&scales[k], 1)).front();
    ASSERT_EQ(one.time_s, batch[k].time_s);
    ASSERT_NE(one.ledger.discharged_C, 0.0);  // the cap acts
    EXPECT_NEAR(one.ledger.discharged_C, batch[k].ledger.discharged_C, 1e-12 * std::abs(one.ledger.discharged_C));
    for (std::size_t s = 0; s < one.time_s.size(); ++s)
      EXPECT_NEAR(batch[k].q_per_m_uC_per_kg[s], one.q_per_m_uC_per_kg[s], 1e-12 * std::abs(one.q_per_m_uC_per_kg[s]) + 1e-18)
          << "replay " << k << ", sample " << s;
  }
}

// The breakdown cap alone scales: the replay at (Delta phi, E_bd) times 3 is
// the one at (3 Delta phi, 3 E_bd), and at -Delta phi it is the negative
// (tolerance 1e-12 of the plateau: the same arithmetic on scaled numbers).
TEST(ReducedKinetics, TheBreakdownReplayScalesWithTheDriveAndTheCapTogether) {
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp);
  const dem::ChargeRecord record = RecordOf(bed, 0.05);
  const dem::ChargeMechanisms at(dem::MakeSubModels(std::vector{Setting("breakdown", {2e4})}, 40.0));
  const dem::ChargeMechanisms tripled(dem::MakeSubModels(std::vector{Setting("breakdown", {6e4})}, 40.0));
  const ReplayedSeries one = ReplayCharging(record, 0.7, at), three = ReplayCharging(record, 2.1, tripled);
  const ReplayedSeries negative = ReplayCharging(record, -0.7, at);
  ASSERT_NE(one.ledger.discharged_C, 0.0);  // the cap acts
  const double plateau = std::abs(three.q_per_m_uC_per_kg.back());
  for (std::size_t s = 0; s < one.time_s.size(); ++s) {
    EXPECT_NEAR(3.0 * one.q_per_m_uC_per_kg[s], three.q_per_m_uC_per_kg[s], 1e-12 * plateau) << "sample " << s;
    EXPECT_NEAR(-one.q_per_m_uC_per_kg[s], negative.q_per_m_uC_per_kg[s], 1e-12 * plateau) << "sample " << s;
  }
  EXPECT_NEAR(3.0 * one.ledger.discharged_C, three.ledger.discharged_C, 1e-12 * std::abs(three.ledger.discharged_C));
}

// The breakdown replay's own fields (the near spheres from its charges, the
// far ones per group, the wall per zone) add nothing where every charge
// scales alike: with a cap that never acts it is the replay without the cap,
// at another Delta phi than the record's, alone and with wall relaxation
// (which scales the zone charges as the wall's). Tolerance 3e-6 of the
// plateau: the corrections vanish but where the replay's charges depart
// from the scaled record's, as its summed pairs make them (measured 1.8e-10
// alone, 4.5e-7 with relaxation; zone charges left unrelaxed gave 3.9e-5).
TEST(ReducedKinetics, TheBreakdownReplaysFieldsVanishWhereEveryChargeScales) {
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp);
  const dem::ChargeRecord record = RecordOf(bed, 0.05);
  for (const bool relaxing : {false, true}) {
    std::vector<dem::MechanismSetting> without, with = {Setting("breakdown", {3e7})};
    if (relaxing) {
      without.push_back(Setting("wall_relaxation", {5.0}));
      with.push_back(Setting("wall_relaxation", {5.0}));
    }
    const ReplayedSeries plain = ReplayCharging(record, 0.37, dem::ChargeMechanisms(dem::MakeSubModels(without, 40.0)));
    const ReplayedSeries capped = ReplayCharging(record, 0.37, dem::ChargeMechanisms(dem::MakeSubModels(with, 40.0)));
    ASSERT_EQ(capped.ledger.discharged_C, 0.0);  // the cap never acts
    ASSERT_EQ(plain.ledger.wall_relaxed_C != 0.0, relaxing);
    double plateau = 0.0;
    for (const double q : plain.q_per_m_uC_per_kg) plateau = std::max(plateau, std::abs(q));
    ASSERT_EQ(plain.time_s, capped.time_s);
    double worst = 0.0;
    for (std::size_t s = 0; s < plain.time_s.size(); ++s) {
      EXPECT_NEAR(capped.q_per_m_uC_per_kg[s], plain.q_per_m_uC_per_kg[s], 3e-6 * plateau)
          << (relaxing ? "with wall relaxation, " : "") << "sample " << s;
      worst = std::max(worst, std::abs(capped.q_per_m_uC_per_kg[s] - plain.q_per_m_uC_per_kg[s]));
    }
    std::printf("%s: worst difference %.2e of |q/m|max\n", relaxing ? "with wall relaxation" : "alone", worst / plateau);
  }
}

// The reduced model's table of the cap alone (ReducedChargingModel::CapTable)
// against a replay at each Delta phi and E_bd: within 0.1 % of the plateau
// where the cap acts at Delta phi or at the next node up (a thirtieth of the
// fidelity test's 3 %; interpolation between nodes 1.8 % apart in Delta phi),
// and exactly (1e-9) where it acts at neither, which the table must know
// from the node above. Delta phi 0 gives zeros. With another mechanism
// beside the cap the model replays directly.
TEST(ReducedKinetics, TheBreakdownTableFollowsTheReplay) {
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp);
  const BedCondition condition{0.05, 0.0, 0.0};
  auto record = std::make_shared<const dem::ChargeRecord>(RecordOf(bed, 0.05));
  const ReducedChargingModel model({{condition, {record}}});
  const std::vector<double> phis = {-0.9, 0.0, 0.05, 0.31, 0.8, 1.7};
  int capped = 0;
  for (const double field : {1e4, 2e4, 5e4, 1e6}) {
    const dem::ChargeMechanisms mechanisms(dem::MakeSubModels(std::vector{Setting("breakdown", {field})}, 40.0));
    for (int pass = 0; pass < 2; ++pass) {  // the second from the nodes the first made
      const auto tabulated = model.SeriesAt(condition, phis, mechanisms);
      ASSERT_EQ(tabulated.size(), phis.size());
      for (std::size_t k = 0; k < phis.size(); ++k) {
        const ReplayedSeries direct = ReplayCharging(*record, phis[k], mechanisms);
        ASSERT_EQ(direct.time_s, tabulated[k].time_s);
        // At the next node up (1.018 times Delta phi) or below.
        const double next_node = std::pow(10.0, 1.0 / ReducedChargingModel::kCapNodesPerDecade);
        const bool acts = ReplayCharging(*record, next_node * phis[k], mechanisms).ledger.discharged_C != 0.0;
        capped += acts && pass == 0;
        double plateau = 0.0;
        for (const double q : direct.q_per_m_uC_per_kg) plateau = std::max(plateau, std::abs(q));
        const double tolerance = acts ? 1e-3 * plateau : 1e-9 * plateau;
        double worst = 0.0;
        for (std::size_t s = 0; s < direct.time_s.size(); ++s) {
          EXPECT_NEAR(tabulated[k].q_per_m_uC_per_kg[s], direct.q_per_m_uC_per_kg[s], tolerance)
              << "E_bd " << field << ", Delta phi " << phis[k] << ", sample " << s;
          worst = std::max(worst, std::abs(tabulated[k].q_per_m_uC_per_kg[s] - direct.q_per_m_uC_per_kg[s]));
        }
        if (pass == 0)
          std::printf("E_bd %g V/m, Delta phi %g eV: %s, worst difference %.2e of |q/m|max\n", field, phis[k],
                      acts ? "capped (or at 1.018 Delta phi)" : "never capped", plateau > 0.0 ? worst / plateau : worst);
        EXPECT_NEAR(tabulated[k].ledger.discharged_C, direct.ledger.discharged_C,
                    acts ? 5e-2 * std::abs(direct.ledger.discharged_C) + 5e-3 * std::abs(direct.particle_charge_C.back())
                         : 1e-30);
      }
    }
  }
  EXPECT_GE(capped, 8);  // most settings are capped; 1 MV/m, 0 and 0.05 eV are not
  // The cap with leakage: no scaling, a replay each.
  const dem::ChargeMechanisms both(
      dem::MakeSubModels(std::vector{Setting("breakdown", {2e4}), Setting("leakage", {3.0})}, 40.0));
  const ReplayedSeries direct = ReplayCharging(*record, 0.8, both);
  EXPECT_EQ(model.Series(condition, 0.8, both).q_per_m_uC_per_kg, direct.q_per_m_uC_per_kg);
}

// The breakdown replay's parts of the record: the near spheres of each event
// (within near_radius_m of its contact point, so at most the bed), the pairs
// summed over a few commits and applied after the commit of their mean; and
// Validate refuses a record whose events name the wrong commit or sphere.
TEST(ReducedKinetics, TheRecordListsNearSpheresAndWhereSummedPairsApply) {
  TempFolder tmp;
  // Samples 10 times sparser than the small bed's, so that more than
  // kPairSumCommits commits fall between two of them.
  ConfigText text = ConfigText::SmallCalibrationBed();
  text.Set("insertion", "z_max_m", "0.014");
  text.Set("output", "sample_interval_s", "5.0e-3");
  app::testing::WriteText(tmp.config(), text.Render());
  const DemBed bed = calibration::BedFromConfig(dem::ReadBedConfig(tmp.config().string()), 1);
  const dem::ChargeRecord record = RecordOf(bed, 0.05);
  ASSERT_EQ(record.Validate(), "");
  EXPECT_GT(record.near_source.size(), 0u);
  EXPECT_DOUBLE_EQ(record.near_radius_m, dem::ChargeRecord::kNearRadii * record.radius_m.front());
  std::size_t summed = 0, deferred = 0;
  for (std::size_t c = 0; c < record.commits(); ++c)
    for (std::uint64_t e = record.commit_first_event[c]; e < record.commit_first_event[c + 1]; ++e) {
      ASSERT_LE(record.event_first_near[e + 1] - record.event_first_near[e], record.mass_kg.size() - 1);
      if (record.flags[e] & dem::ChargeRecord::kWall) {
        EXPECT_EQ(record.apply_after_commit[e], c);
      } else {
        ++summed;
        if (record.apply_after_commit[e] < c) ++deferred;
      }
    }
  EXPECT_GT(summed, 0u);
  EXPECT_EQ(deferred, summed);  // a pair's mean lies at or before the last commit of the interval
  // Sum commits: each after at most kPairSumCommits commits since the sum
  // commit or sample before, naming only those; more than one per sample.
  std::vector<std::size_t> sum_commits;
  std::uint64_t window = 0;
  std::size_t next_sample = 0;
  for (std::size_t c = 0; c < record.commits(); ++c) {
    while (next_sample < record.samples() && record.sample_commits[next_sample] <= c)
      window = std::max<std::uint64_t>(window, record.sample_commits[next_sample++]);
    const std::uint64_t begin = record.commit_first_event[c], end = record.commit_first_event[c + 1];
    if (begin == end || record.apply_after_commit[begin] == c) continue;
    sum_commits.push_back(c);
    EXPECT_LE(c - window, dem::ChargeRecord::kPairSumCommits) << "sum commit " << c;
    for (std::uint64_t e = begin; e < end; ++e) {
      EXPECT_GE(record.apply_after_commit[e], window) << "event " << e;
      EXPECT_LT(record.apply_after_commit[e], c) << "event " << e;
    }
    window = c + 1;
  }
  std::size_t by_count = 0;  // sum commits not at a sample
  for (const std::size_t c : sum_commits)
    by_count += std::find(record.sample_commits.begin(), record.sample_commits.end(), c + 1) == record.sample_commits.end();
  std::printf("%zu commits, %zu samples, %zu sum commits (%zu not at a sample)\n", record.commits(), record.samples(),
              sum_commits.size(), by_count);
  EXPECT_GT(by_count, 0u);
  auto refused = [&](auto&& damage) {
    dem::ChargeRecord bad = record;
    damage(bad);
    return bad.Validate();
  };
  std::size_t wall_event = 0;
  while (!(record.flags[wall_event] & dem::ChargeRecord::kWall)) ++wall_event;
  EXPECT_NE(refused([&](dem::ChargeRecord& r) { r.apply_after_commit[wall_event] += 1; }), "");
  EXPECT_NE(refused([&](dem::ChargeRecord& r) { r.near_source.back() = static_cast<std::uint32_t>(r.mass_kg.size()); }),
            "");
  EXPECT_NE(refused([&](dem::ChargeRecord& r) { r.event_first_near.pop_back(); }), "");
  EXPECT_NE(refused([&](dem::ChargeRecord& r) { r.sample_group.back() = dem::ChargeRecord::kGroups; }), "");
  // A summed pair applied after a commit of the sample before its own.
  std::size_t after = 0;  // the first sample after a commit
  while (after < record.samples() && record.sample_commits[after] == 0) ++after;
  ASSERT_LT(after, record.samples());
  std::uint64_t pair_event = record.events();
  for (std::uint64_t e = record.commit_first_event[record.sample_commits[after]]; e < record.events(); ++e)
    if (!(record.flags[e] & dem::ChargeRecord::kWall)) {
      pair_event = e;
      break;
    }
  ASSERT_LT(pair_event, record.events());
  EXPECT_NE(refused([&](dem::ChargeRecord& r) { r.apply_after_commit[pair_event] = 0; }), "");
  // A summed pair applied after a commit before the sum commit before its own.
  ASSERT_GE(sum_commits.size(), 2u);
  const std::size_t second = 1;
  EXPECT_NE(refused([&](dem::ChargeRecord& r) {
              r.apply_after_commit[r.commit_first_event[sum_commits[second]]] =
                  static_cast<std::uint32_t>(sum_commits[second - 1] - 1);
            }),
            "");
}

TEST(ReducedKinetics, RecordsSurviveTheCacheExactly) {
  TempFolder tmp;
  const DemBed bed = SmallBed(tmp);
  const dem::ChargeRecord record = RecordOf(bed, 0.05);
  const RecordCache cache((tmp.case_dir() / "cache").string());
  EXPECT_FALSE(cache.Load("a key").has_value());
  cache.Store("a key", record);
  const auto back = cache.Load("a key");
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(back->transfer_m2, record.transfer_m2);
  EXPECT_EQ(back->touching, record.touching);
  EXPECT_EQ(back->acceleration, record.acceleration);
  EXPECT_EQ(back->near_source, record.near_source);
  EXPECT_EQ(back->near_field_V_per_m_per_C, record.near_field_V_per_m_per_C);
  EXPECT_EQ(back->apply_after_commit, record.apply_after_commit);
  EXPECT_EQ(back->sample_group, record.sample_group);
  EXPECT_EQ(back->patch_zone, record.patch_zone);
  EXPECT_EQ(back->commit_wall_zone_charge_C, record.commit_wall_zone_charge_C);
  EXPECT_EQ(back->wall_zone_field_V_per_m_per_C, record.wall_zone_field_V_per_m_per_C);
  EXPECT_EQ(back->ring_edge_m[2], record.ring_edge_m[2]);
  EXPECT_FALSE(cache.Load("another key").has_value());
  const std::vector<std::uint8_t> bytes = SerializeRecord(record);
  const dem::ChargeRecord unpacked = DeserializeRecord(bytes.data(), bytes.size());
  EXPECT_EQ(SerializeRecord(unpacked), bytes);  // every array and scalar came back
  EXPECT_EQ(unpacked.particle_field_V_per_m, record.particle_field_V_per_m);
  EXPECT_EQ(unpacked.flags, record.flags);
  EXPECT_THROW(DeserializeRecord(bytes.data(), bytes.size() / 2), InputError);
  EXPECT_THROW(DeserializeRecord(bytes.data(), bytes.size() - 1), InputError);
  // A damaged file is a miss.
  std::filesystem::resize_file(cache.PathFor("a key"), std::filesystem::file_size(cache.PathFor("a key")) / 2);
  EXPECT_FALSE(cache.Load("a key").has_value());
}

}  // namespace
}  // namespace tribo::calibration
