// The diagnosis's decision (detail/diagnosis_verdict.hpp) on hand-made
// candidate scores: detection, the pairs, parsimony within the AICc margin.
#include "tribo/calibration/detail/diagnosis_verdict.hpp"

#include <gtest/gtest.h>

namespace tribo::calibration::detail {
namespace {

CandidateFit Fit(std::vector<std::string> mechanisms, double aicc, double p_value, double lrt_p_value) {
  CandidateFit f;
  f.mechanisms = mechanisms;
  for (const auto& k : mechanisms) f.name += (f.name.empty() ? "" : "+") + k;
  f.aicc = aicc;
  f.p_value = p_value;
  f.lrt_p_value = lrt_p_value;
  return f;
}

TEST(DiagnosisVerdict, NothingDetectedWhenTheBaselineFitsAndNoTestPasses) {
  DiagnosisReport r;
  r.baseline = Fit({}, 100.0, 0.3, 1.0);
  r.candidates = {Fit({"leakage"}, 99.0, 0.4, 0.01)};  // 0.01 > 1e-3 / 8
  const Detection d = DetectMismatch(r, 8, {});
  EXPECT_FALSE(d.detected);
  EXPECT_DOUBLE_EQ(d.bonferroni, 1e-3 / 8);
  EXPECT_FALSE(PairsWanted(d, r, {}));
  EXPECT_EQ(DecideVerdict(d, {}, r), -1);
  EXPECT_EQ(r.verdict, Verdict::kNoMissingPhysics);
  EXPECT_EQ(r.chosen, -1);
}

TEST(DiagnosisVerdict, TheSimplerOfTwoWithinTheMarginIsChosen) {
  DiagnosisReport r;
  r.baseline = Fit({}, 300.0, 1e-9, 1.0);
  r.candidates = {Fit({"leakage", "initial_charge"}, 100.0, 0.2, 1e-20), Fit({"leakage"}, 101.5, 0.1, 1e-19),
                  Fit({"breakdown"}, 101.9, 0.1, 1e-19), Fit({"wall_relaxation"}, 150.0, 1e-4, 1e-10)};
  const Detection d = DetectMismatch(r, 8, {});
  EXPECT_TRUE(d.detected);
  EXPECT_EQ(DecideVerdict(d, {}, r), 1);
  EXPECT_EQ(r.verdict, Verdict::kExplained);
  EXPECT_EQ(r.chosen, 1);
  // The pair holds the chosen mechanism (it adds to it); breakdown is as good.
  EXPECT_EQ(r.equally_good, (std::vector<int>{2}));
}

TEST(DiagnosisVerdict, NotExplainedWhenTheBestAttemptMisfits) {
  DiagnosisReport r;
  r.baseline = Fit({}, 300.0, 1e-9, 1.0);
  r.candidates = {Fit({"leakage"}, 200.0, 1e-5, 1e-12)};
  const Detection d = DetectMismatch(r, 8, {});
  EXPECT_TRUE(PairsWanted(d, r, {}));
  EXPECT_EQ(DecideVerdict(d, {}, r), 0);
  EXPECT_EQ(r.verdict, Verdict::kNotExplained);
  EXPECT_EQ(r.chosen, -1);
}

TEST(DiagnosisVerdict, Names) {
  EXPECT_STREQ(VerdictName(Verdict::kNoMissingPhysics), "no missing physics detected");
  EXPECT_STREQ(VerdictName(Verdict::kExplained), "explained");
  EXPECT_STREQ(VerdictName(Verdict::kNotExplained), "mismatch located, not explained by the library");
}

}  // namespace
}  // namespace tribo::calibration::detail
