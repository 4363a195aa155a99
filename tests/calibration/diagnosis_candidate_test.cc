// A diagnosis candidate's search coordinates come from the mechanism
// registry alone (detail/diagnosis_candidate.hpp): which candidates are
// linear in Delta phi, which parameter is solved in closed form, the ranges
// searched and which mechanisms may be paired. No replay is run here.
#include "tribo/calibration/detail/diagnosis_candidate.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "tribo/dem/errors.hpp"

namespace tribo::calibration::detail {
namespace {

// Two humidities, two mass loadings, three times each.
ExperimentTable SmallTable() {
  ExperimentTable t;
  int line = 1;
  for (const double rh : {60.0, 20.0})
    for (const double mass : {0.1, 0.05})
      for (const double time : {1.0, 2.0, 0.5}) {
        Measurement m;
        m.rh_percent = rh;
        m.mass_loading_g = mass;
        m.time_s = time;
        m.q_per_m_uC_per_kg = -time;
        m.sigma_uC_per_kg = 0.1;
        m.line = ++line;
        t.rows.push_back(m);
      }
  return t;
}

class CandidateTest : public ::testing::Test {
 protected:
  const Layout layout_ = MakeLayout(SmallTable());
  const ReducedChargingModel model_{ReducedChargingModel::Records{}};
};

TEST_F(CandidateTest, TheLayoutIndexesHumiditiesConditionsAndTimes) {
  ASSERT_EQ(layout_.n(), 12u);
  EXPECT_EQ(layout_.rh, (std::vector<double>{20.0, 60.0}));
  ASSERT_EQ(layout_.conditions.size(), 2u);
  EXPECT_EQ(layout_.conditions[0].mass_loading_g, 0.05);
  EXPECT_EQ(layout_.times[0], (std::vector<double>{0.5, 1.0, 2.0}));
  // The first row: RH 60 % (index 1), 0.1 g (index 1), 1 s (index 1).
  EXPECT_EQ(layout_.h[0], 1);
  EXPECT_EQ(layout_.c[0], 1);
  EXPECT_EQ(layout_.t[0], 1);
  EXPECT_THROW(LayoutWithCorrection(SmallTable(), std::vector<double>(11, 0.0)), InputError);
}

TEST_F(CandidateTest, TheBaselineSolvesDeltaPhiInClosedForm) {
  const Candidate c(layout_, model_, {});
  EXPECT_TRUE(c.linear());
  EXPECT_TRUE(c.slots().empty());
  EXPECT_EQ(c.linear_size(), 2u);  // Delta phi at each humidity
  EXPECT_EQ(c.closed_form_free(), -1);
}

TEST_F(CandidateTest, AHumidityDependentParameterIsSearchedPerHumidity) {
  const Candidate c(layout_, model_, {"leakage"});
  EXPECT_TRUE(c.linear());
  ASSERT_EQ(c.slots().size(), 2u);
  EXPECT_EQ(c.slots()[0].h, 0);
  EXPECT_EQ(c.slots()[1].h, 1);
  EXPECT_TRUE(c.frees()[0].log_scale);
  EXPECT_DOUBLE_EQ(c.Lower(0), std::log10(0.1));
  EXPECT_DOUBLE_EQ(c.Upper(0), 7.0);
  const std::vector<double> start = c.Start({0.5, 0.4});  // the default, 100 s, at both
  ASSERT_EQ(start.size(), 2u);
  EXPECT_DOUBLE_EQ(start[0], 2.0);
  EXPECT_DOUBLE_EQ(start[1], 2.0);
}

TEST_F(CandidateTest, ANonlinearMechanismSearchesDeltaPhiToo) {
  for (const char* k : {"breakdown", "wall_adhesion"}) {
    SCOPED_TRACE(k);
    const Candidate c(layout_, model_, {k});
    EXPECT_FALSE(c.linear());
    EXPECT_EQ(c.linear_size(), 0u);
    int delta_phi_slots = 0;
    for (const Slot& s : c.slots()) delta_phi_slots += s.free < 0 ? 1 : 0;
    EXPECT_EQ(delta_phi_slots, 2);
    const std::vector<double> start = c.Start({0.5, 0.4});
    EXPECT_EQ(c.DeltaPhiSlot(start, 0), 0.5);
    EXPECT_EQ(c.DeltaPhiSlot(start, 1), 0.4);
  }
}

TEST_F(CandidateTest, TheInitialChargeIsSolvedWithDeltaPhi) {
  const Candidate c(layout_, model_, {"initial_charge"});
  EXPECT_TRUE(c.linear());
  EXPECT_TRUE(c.slots().empty()) << "the spread and the seed are held, (q/m)_0 is solved";
  ASSERT_EQ(c.closed_form_free(), 0);
  EXPECT_TRUE(c.frees()[0].linear);
  EXPECT_EQ(c.linear_size(), 3u);
  // Its basis replays at (q/m)_0 = 1; a fit's values carry the solved one.
  EXPECT_EQ(c.ValuesAt({}, 0), (std::vector<std::vector<double>>{{1.0, 0.0, 1.0}}));
  EXPECT_EQ(c.ValuesAt({}, 1, -3.0), (std::vector<std::vector<double>>{{-3.0, 0.0, 1.0}}));
  // Paired with a nonlinear mechanism it becomes a search coordinate.
  const Candidate pair(layout_, model_, {"initial_charge", "breakdown"});
  EXPECT_FALSE(pair.linear());
  EXPECT_FALSE(pair.frees()[0].linear);
}

TEST_F(CandidateTest, TheWallAdhesionSearchStartsAtAThousandthOfTheWeight) {
  const Candidate c(layout_, model_, {"wall_adhesion"});
  ASSERT_EQ(c.frees().size(), 1u);
  EXPECT_EQ(c.frees()[0].lower, -3.0);  // MechanismParameter::diagnosis_min_value 1e-3, in log10
  EXPECT_DOUBLE_EQ(c.frees()[0].upper, 6.0);
}

TEST_F(CandidateTest, UnknownKeywordsAreRefused) {
  EXPECT_THROW(Candidate(layout_, model_, {"magic"}), InputError);
}

TEST(CanBePaired, NotTwoContactAreaLaws) {
  EXPECT_FALSE(CanBePaired("new_area_only", "rough_contact"));
  EXPECT_FALSE(CanBePaired("rough_contact", "new_area_only"));
  EXPECT_TRUE(CanBePaired("rough_contact", "leakage"));
  EXPECT_TRUE(CanBePaired("leakage", "initial_charge"));
  EXPECT_TRUE(CanBePaired("leakage", "wall_relaxation"));
}

}  // namespace
}  // namespace tribo::calibration::detail
