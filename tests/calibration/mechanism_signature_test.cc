// The signatures in q/m(t) that docs/physics.md claims for the charge mechanisms,
// in vibrated beds of the calibration tests' small bed (about 100 and 200
// spheres): each mechanism against the baseline at the same packing.
#include <gtest/gtest.h>

#include <cmath>

#include "../apps/simulate_test_support.hpp"
#include "tribo/dem/bed_config.hpp"
#include "tribo/calibration/dem_response.hpp"

namespace tribo::calibration {
namespace {

using app::testing::ConfigText;
using app::testing::TempFolder;

constexpr double kTime_s = 2.0;  // experiment time, 0.02 s of vibration at alpha = 100

DemBed BedWith(const TempFolder& tmp, const std::function<void(ConfigText&)>& mechanisms) {
  ConfigText text = ConfigText::SmallCalibrationBed();
  text.Set("insertion", "z_max_m", "0.014");
  mechanisms(text);
  app::testing::WriteText(tmp.config(), text.Render());
  return calibration::BedFromConfig(dem::ReadBedConfig(tmp.config().string()), 1);
}

double LateQPerM(const DemBed& bed, double mass_g) {
  return SimulateChargeSeries(bed, BedCondition{mass_g, 0.0, 0.0}, 0.8, kTime_s, 40.0).q_per_m_uC_per_kg.back();
}

TEST(MechanismSignature, LeakageLowersLateQPerMByAFractionNearlyIndependentOfMass) {
  TempFolder tmp;
  const DemBed base = BedWith(tmp, [](ConfigText&) {});
  const DemBed leak = BedWith(tmp, [](ConfigText& c) { c.Set("charging.leakage", "time_constant_s", "1.0"); });
  double ratio[2];
  const double masses[2] = {0.05, 0.1};
  for (int k = 0; k < 2; ++k) {
    const double b = LateQPerM(base, masses[k]), l = LateQPerM(leak, masses[k]);
    ASSERT_LT(b, 0.0);
    ratio[k] = l / b;
    std::printf("mass %.2f g: baseline %.4f, leakage %.4f uC/kg, ratio %.3f\n", masses[k], b, l, ratio[k]);
  }
  for (const double r : ratio) EXPECT_LT(r, 0.85) << "late q/m below the baseline";
  EXPECT_NEAR(ratio[0], ratio[1], 0.1 * ratio[0]) << "a relative drop that changes little with mass loading";
}

TEST(MechanismSignature, InitialChargeOffsetsTheStartAndBreakdownCapsTheCharge) {
  TempFolder tmp;
  const DemBed start = BedWith(tmp, [](ConfigText& c) { c.Set("charging.initial_charge", "q_per_m_uC_per_kg", "-0.5"); });
  const auto series = SimulateChargeSeries(start, BedCondition{0.05, 0.0, 0.0}, 0.8, kTime_s, 40.0);
  EXPECT_NEAR(series.q_per_m_uC_per_kg.front(), -0.5, 1e-9);
  const DemBed base = BedWith(tmp, [](ConfigText&) {});
  const DemBed capped =
      BedWith(tmp, [](ConfigText& c) { c.Set("charging.breakdown", "breakdown_field_V_per_m", "1.0e4"); });
  const double b = LateQPerM(base, 0.05), k = LateQPerM(capped, 0.05);
  std::printf("baseline %.4f, breakdown at 0.01 MV/m %.4f uC/kg\n", b, k);
  EXPECT_LT(std::abs(k), 0.9 * std::abs(b)) << "the cap holds q/m below the baseline";
}

}  // namespace
}  // namespace tribo::calibration

namespace tribo::calibration {
namespace {

// q/m at 10 s of experiment time of the 0.1 g small bed shaken at `amplitude_m`
// (20 Hz), settled for 0.15 s first (the spheres fall from up to 14 mm).
double QPerMAtAmplitude(const TempFolder& tmp, double amplitude_m, const std::function<void(ConfigText&)>& mechanisms) {
  const DemBed bed = BedWith(tmp, [&](ConfigText& c) {
    c.Set("vibration", "amplitude_m", std::to_string(amplitude_m)).Set("run", "settle_time_s", "0.15");
    mechanisms(c);
  });
  return SimulateChargeSeries(bed, BedCondition{0.1, 0.0, 0.0}, 0.8, 10.0, 40.0).q_per_m_uC_per_kg.back();
}

TEST(MechanismSignature, TheAreaLawsShowWhenTheVibrationIntensityChanges) {
  // Against the baseline at the same amplitude: a rough contact (gamma 1.5)
  // gains with the impact speed, new-area-only loses most where contacts
  // last (weak shaking).
  TempFolder tmp;
  auto none = [](ConfigText&) {};
  auto rough = [](ConfigText& c) { c.Set("charging.rough_contact", "overlap_exponent", "1.5"); };
  auto new_area = [](ConfigText& c) { c.Set("charging.new_area_only", "enabled", "true"); };
  double rough_ratio[2], new_ratio[2];
  const double amplitudes[2] = {0.9e-3, 2.0e-3};  // Gamma 1.45 and 3.2
  for (int k = 0; k < 2; ++k) {
    const double base = QPerMAtAmplitude(tmp, amplitudes[k], none);
    rough_ratio[k] = QPerMAtAmplitude(tmp, amplitudes[k], rough) / base;
    new_ratio[k] = QPerMAtAmplitude(tmp, amplitudes[k], new_area) / base;
    std::printf("A %.1f mm: baseline %.4f uC/kg; rough / baseline %.3f, new area / baseline %.3f\n",
                1e3 * amplitudes[k], base, rough_ratio[k], new_ratio[k]);
  }
  EXPECT_GT(rough_ratio[1], rough_ratio[0] + 0.1);
  EXPECT_LT(new_ratio[0], new_ratio[1]);
  // Below Gamma = 1 the bed rests on the base and only breathes: the paper's
  // form keeps charging on every growth, new-area-only stops.
  const double resting = QPerMAtAmplitude(tmp, 0.3e-3, none), resting_new = QPerMAtAmplitude(tmp, 0.3e-3, new_area);
  std::printf("A 0.3 mm (Gamma 0.48): baseline %.4f uC/kg, new area / baseline %.3f\n", resting, resting_new / resting);
  EXPECT_LT(resting_new / resting, 0.5);
}

}  // namespace
}  // namespace tribo::calibration
