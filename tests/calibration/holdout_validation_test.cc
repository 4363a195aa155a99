// The held-out validation (holdout_validation.hpp) on a hand-made case: a
// forward model q/m = Delta phi k(m) t, readings at the fitted masses made by
// it exactly, and held-out readings off by known amounts.
#include "tribo/calibration/holdout_validation.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration {
namespace {

// q/m = Delta phi k(m) t with k = -m (per g and s).
class ProportionalModel : public ForwardModel {
 public:
  Prediction Predict(double phi, const Measurement& m) const override {
    const double per_eV = -m.mass_loading_g * m.time_s;
    return {phi * per_eV, per_eV};
  }
};

Measurement Reading(int line, double rh, double mass, double time, double q, double sigma) {
  Measurement m;
  m.line = line;
  m.rh_percent = rh;
  m.mass_loading_g = mass;
  m.time_s = time;
  m.q_per_m_uC_per_kg = q;
  m.sigma_uC_per_kg = sigma;
  return m;
}

ExperimentTable Table() {
  // Delta phi 0.5 at RH 30: the 1 g readings exact, the 2 g readings off
  // by -1 and +3 (sigma 2); at RH 60 Delta phi 0.25, the 2 g one off by +1.
  ExperimentTable t;
  t.rows = {Reading(2, 30, 1.0, 1.0, -0.5, 0.1),  Reading(3, 30, 1.0, 2.0, -1.0, 0.1),
            Reading(4, 30, 2.0, 1.0, 0.0, 2.0),   Reading(5, 30, 2.0, 2.0, -5.0, 2.0),
            Reading(6, 60, 1.0, 2.0, -0.5, 0.1),  Reading(7, 60, 2.0, 2.0, -2.0, 1.0)};
  return t;
}

TEST(HoldoutValidation, TheErrorsOfTheHeldOutReadings) {
  const HoldoutValidation v = ValidateHeldOut(Table(), {2.0}, ProportionalModel(), {});
  EXPECT_EQ(v.humidities, 2);
  ASSERT_EQ(v.readings.size(), 3u);
  // RH 30, 2 g, t 1: predicted -1, measured 0.
  EXPECT_EQ(v.readings[0].line, 4);
  EXPECT_NEAR(v.readings[0].predicted_uC_per_kg, -1.0, 1e-9);
  EXPECT_NEAR(v.readings[0].error_uC_per_kg, -1.0, 1e-9);
  EXPECT_NEAR(v.readings[0].normalized_error, -0.5, 1e-9);
  EXPECT_NEAR(v.readings[1].error_uC_per_kg, 3.0, 1e-9);  // predicted -2, measured -5
  ASSERT_EQ(v.conditions.size(), 2u);
  const HeldOutCondition& c = v.conditions[0];
  EXPECT_EQ(c.rh_percent, 30.0);
  EXPECT_EQ(c.mass_loading_g, 2.0);
  EXPECT_EQ(c.num_points, 2);
  EXPECT_EQ(c.fit_points, 2);
  EXPECT_NEAR(c.work_function_difference_eV, 0.5, 1e-9);
  EXPECT_NEAR(c.rms_error_uC_per_kg, std::sqrt((1.0 + 9.0) / 2.0), 1e-9);
  EXPECT_NEAR(c.rms_normalized_error, std::sqrt((0.25 + 2.25) / 2.0), 1e-9);
  EXPECT_NEAR(c.max_abs_normalized_error, 1.5, 1e-9);
  EXPECT_NEAR(v.conditions[1].work_function_difference_eV, 0.25, 1e-9);
  EXPECT_NEAR(v.conditions[1].rms_error_uC_per_kg, 1.0, 1e-9);  // predicted -1, measured -2
  // Over all three held-out readings: errors -1, 3, 1.
  EXPECT_NEAR(v.rms_error_uC_per_kg, std::sqrt((1.0 + 9.0 + 1.0) / 3.0), 1e-9);
}

TEST(HoldoutValidation, TheHeldOutMassesMustBeSomeOfTheTables) {
  const ExperimentTable t = Table();
  EXPECT_NO_THROW(CheckHoldout(t, {2.0 + 1e-12}, "t.csv"));  // the same mass to 1e-9
  try {
    CheckHoldout(t, {3.0}, "t.csv");
    ADD_FAILURE() << "a mass the table does not have was accepted";
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(), "--holdout-mass 3: not a mass loading of t.csv (it has 1, 2)");
  }
  try {
    CheckHoldout(t, {1.0, 2.0}, "t.csv");
    ADD_FAILURE() << "holding out every mass was accepted";
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(), "--holdout-mass: at rh_percent 30 every reading of t.csv is held out, so nothing is left "
                           "to fit Delta phi there");
  }
  EXPECT_THROW(CheckHoldout(t, {}, "t.csv"), ConfigError);
}

}  // namespace
}  // namespace tribo::calibration
