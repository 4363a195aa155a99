// Fidelity of the reduced forward model (label slow, issue 14): on the
// bundled calibration bed (data/configs/calibration_bed.toml, two threads) at
// its three mass loadings, q/m of the reduced model (the baseline's record and
// the record of an initial charge's relaxation, as a fit builds it) against the
// coupled DEM with each mechanism switched on, at the table's times 10-50 s,
// Delta phi = 0.56 eV (the bed's curve at RH 50 %). The tolerance at each
// time: the 3 % of the plateau or half the σ of the bundled table's
// reading there (data/tables/default_experiment.csv, RH 50 %, the same mass
// and time), whichever is larger. Prints the table the docs/validation.md holds.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>

#include "tribo/dem/bed_config.hpp"
#include "tribo/calibration/dem_response.hpp"
#include "tribo/calibration/experiment_table.hpp"
#include "tribo/calibration/reduced_kinetics.hpp"

namespace tribo::calibration {
namespace {

constexpr double kDeltaPhi_eV = 0.56;
constexpr double kTime_s = 50.0;
const double kTimes_s[] = {10.0, 20.0, 30.0, 40.0, 50.0};

const DemBed& Bed() {
  static const DemBed bed = calibration::BedFromConfig(
      dem::ReadBedConfig(std::string(TRIBOCAL_SOURCE_DIR) + "/data/configs/calibration_bed.toml"), 2);
  return bed;
}

dem::MechanismSetting Setting(const std::string& keyword, std::vector<double> values) {
  dem::MechanismSetting s{keyword, {}};
  for (const double v : values) s.parameters.push_back(dem::HumidityDependent::Constant(v));
  return s;
}

// sigma of the bundled table's reading at RH 50 %, this mass and time.
double TableSigma(double mass_g, double time_s) {
  static const ExperimentTable table =
      ReadExperimentTable(std::string(TRIBOCAL_SOURCE_DIR) + "/data/tables/default_experiment.csv");
  for (const Measurement& m : table.AtHumidity(50.0))
    if (std::abs(m.mass_loading_g - mass_g) < 1e-9 && std::abs(m.time_s - time_s) < 1e-9) return m.sigma_uC_per_kg;
  ADD_FAILURE() << "the bundled table has no reading at RH 50 %, " << mass_g << " g, " << time_s << " s";
  return 0.0;
}

// The largest |reduced - DEM| at the table's times over the tolerance there:
// `relative` of the plateau |q/m| (the DEM's at 50 s), or, for the
// mechanisms, half the table's sigma if larger. Prints the largest
// difference over the plateau and over the table's sigma.
double Mismatch(const ReducedChargingModel& model, double mass_g, const dem::MechanismSetting* setting,
                const char* label, double relative) {
  DemBed bed = Bed();
  if (setting) bed.mechanisms = {*setting};
  const BedCondition condition{mass_g, 0.0, 0.0};
  const ChargeSeries dem = SimulateChargeSeries(bed, condition, kDeltaPhi_eV, kTime_s, 50.0);
  const dem::ChargeMechanisms mechanisms(dem::MakeSubModels(bed.mechanisms, 50.0));
  const ChargingResponse reduced = model.Series(condition, kDeltaPhi_eV, mechanisms).AsResponse();
  const ChargingResponse full{dem.time_s, dem.q_per_m_uC_per_kg};
  const double plateau = std::abs(full.At(kTime_s));
  double worst = 0.0, worst_sigma = 0.0, worst_tolerance = 0.0;
  for (const double t : kTimes_s) {
    const double difference = std::abs(reduced.At(t) - full.At(t)), sigma = TableSigma(mass_g, t);
    const double tolerance = setting ? std::max(relative * plateau, 0.5 * sigma) : relative * plateau;
    worst = std::max(worst, difference);
    worst_sigma = std::max(worst_sigma, difference / sigma);
    worst_tolerance = std::max(worst_tolerance, difference / tolerance);
  }
  std::printf("| %s | %.2f | %.3f | %.3f | %.2f %% | %.2f |\n", label, mass_g, full.At(kTime_s), reduced.At(kTime_s),
              100.0 * worst / plateau, worst_sigma);
  std::fflush(stdout);
  return worst_tolerance;
}

TEST(ReducedFidelity, BaselineWithinOnePercentAndEveryMechanismWithinThree) {
  const struct {
    const char* label;
    dem::MechanismSetting setting;
  } cases[] = {
      {"leakage tau 100 s", Setting("leakage", {100.0})},
      {"leakage tau 20 s", Setting("leakage", {20.0})},
      {"wall_relaxation tau 100 s", Setting("wall_relaxation", {100.0})},
      {"wall_relaxation tau 20 s", Setting("wall_relaxation", {20.0})},
      {"breakdown 0.5 MV/m", Setting("breakdown", {5e5})},
      {"breakdown 0.2 MV/m", Setting("breakdown", {2e5})},
      {"initial_charge -2 uC/kg, s 0.3", Setting("initial_charge", {-2.0, 0.3, 1.0})},
      {"initial_charge -8 uC/kg, s 0.5", Setting("initial_charge", {-8.0, 0.5, 1.0})},
      {"wall_adhesion ratio 0.05", Setting("wall_adhesion", {0.05})},
      {"wall_adhesion ratio 0.01", Setting("wall_adhesion", {0.01})},
      {"new_area_only", Setting("new_area_only", {})},
      {"rough_contact gamma 1.25", Setting("rough_contact", {1.25, 1e-6})},
      {"rough_contact gamma 1.5", Setting("rough_contact", {1.5, 1e-6})},
      {"wall_contamination f 0.3, n 1e4", Setting("wall_contamination", {0.3, 1e4})},
      {"wall_contamination f 0.6, n 2e3", Setting("wall_contamination", {0.6, 2e3})},
  };
  // TRIBOCAL_FIDELITY_ONLY=word: only the settings whose label contains it
  // (for a look at one mechanism; the test then checks those alone).
  const char* only = std::getenv("TRIBOCAL_FIDELITY_ONLY");
  std::printf("| setting | mass (g) | DEM q/m at 50 s (uC/kg) | reduced | worst difference at 10-50 s (of the plateau) | (of the table's sigma) |\n");
  std::printf("|---|---|---|---|---|---|\n");
  for (const double mass : {0.25, 0.5, 1.0}) {
    const BedCondition condition{mass, 0.0, 0.0};
    auto record = std::make_shared<dem::ChargeRecord>(), relaxation = std::make_shared<dem::ChargeRecord>();
    SimulateChargeSeries(Bed(), condition, 1.0, kTime_s, std::nullopt, {}, record.get());
    SimulateRelaxationRecord(Bed(), condition, kTime_s, {}, relaxation.get());
    const ReducedChargingModel model({{condition, {record}}}, {{condition, {relaxation}}});
    EXPECT_LT(Mismatch(model, mass, nullptr, "baseline", 0.01), 1.0);
    for (const auto& c : cases) {
      if (only != nullptr && std::string(c.label).find(only) == std::string::npos) continue;
      EXPECT_LT(Mismatch(model, mass, &c.setting, c.label, 0.03), 1.0) << c.label << ", " << mass << " g";
    }
  }
}

}  // namespace
}  // namespace tribo::calibration
