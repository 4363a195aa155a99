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
  f.f_p_value = lrt_p_value;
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
  EXPECT_EQ(DecideVerdict(d, {}, {}, r), -1);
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
  EXPECT_EQ(DecideVerdict(d, {}, {}, r), 1);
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
  EXPECT_EQ(DecideVerdict(d, {}, {}, r), 0);
  EXPECT_EQ(r.verdict, Verdict::kNotExplained);
  EXPECT_EQ(r.chosen, -1);
}

TEST(DiagnosisVerdict, AMisfitWithoutStructureIsTheSigmaNotPhysicsUnlessSigmaIsTrusted) {
  // The baseline misfits (p 1e-4), its residuals carry no structure and no
  // mechanism's improvement passes: with the scale free, nothing is
  // detected and the sigma are blamed; with trusted sigma, a mismatch.
  DiagnosisReport r;
  r.baseline = Fit({}, 200.0, 1e-4, 1.0);
  r.candidates = {Fit({"leakage"}, 199.0, 1e-4, 0.05)};
  const Detection free = DetectMismatch(r, 8, {});
  EXPECT_FALSE(free.detected);
  EXPECT_TRUE(free.sigma_only);
  EXPECT_EQ(DecideVerdict(free, {}, {}, r), -1);
  EXPECT_EQ(r.verdict, Verdict::kNoMissingPhysics);
  DiagnosisOptions trusted;
  trusted.sigma_trusted = true;
  const Detection exact = DetectMismatch(r, 8, trusted);
  EXPECT_TRUE(exact.detected);
  EXPECT_FALSE(exact.sigma_only);
  // Structure in the baseline's residuals detects a mismatch with the scale free too.
  r.baseline_structured = true;
  EXPECT_TRUE(DetectMismatch(r, 8, {}).detected);
}

TEST(DiagnosisVerdict, AWhiteCandidateExplainsAlthoughItsChiSquareMisfitsWhenTheScaleIsFree) {
  DiagnosisReport r;
  r.baseline = Fit({}, 400.0, 1e-30, 1.0);
  CandidateFit c = Fit({"leakage"}, 150.0, 1e-6, 1e-30);
  c.chi2 = 90.0;  // chi^2/dof 2.25: sigma too small by 1.5
  c.readings = 42;
  c.fitted = 2;
  r.candidates = {c};
  const Detection d = DetectMismatch(r, 8, {});
  ASSERT_TRUE(d.detected);
  const auto white = [](const CandidateFit&) { return true; };
  const auto structured = [](const CandidateFit&) { return false; };
  EXPECT_EQ(DecideVerdict(d, {}, white, r), 0);
  EXPECT_EQ(r.verdict, Verdict::kExplained);
  DiagnosisReport s = r;
  DecideVerdict(d, {}, structured, s);
  EXPECT_EQ(s.verdict, Verdict::kNotExplained);
  // Beyond the largest sigma scale allowed (3), white residuals do not save it.
  DiagnosisReport t = r;
  t.candidates[0].chi2 = 40.0 * 10.0;
  DecideVerdict(d, {}, white, t);
  EXPECT_EQ(t.verdict, Verdict::kNotExplained);
  // With trusted sigma a misfit is a misfit.
  DiagnosisOptions trusted;
  trusted.sigma_trusted = true;
  DiagnosisReport u = r;
  DecideVerdict(DetectMismatch(u, 8, trusted), trusted, white, u);
  EXPECT_EQ(u.verdict, Verdict::kNotExplained);
}

TEST(DiagnosisVerdict, ExplainingNeedsAnAiccMargin) {
  DiagnosisReport r;
  r.baseline = Fit({}, 100.0, 1e-3, 1.0);
  r.baseline_structured = true;
  r.candidates = {Fit({"leakage"}, 99.0, 0.5, 0.2)};
  const Detection d = DetectMismatch(r, 8, {});
  ASSERT_TRUE(d.detected);
  EXPECT_EQ(DecideVerdict(d, {}, {}, r), 0);
  EXPECT_EQ(r.verdict, Verdict::kNotExplained);  // 1 below the baseline's AICc, the margin is 2
}

TEST(DiagnosisVerdict, Names) {
  EXPECT_STREQ(VerdictName(Verdict::kNoMissingPhysics), "no missing physics detected");
  EXPECT_STREQ(VerdictName(Verdict::kExplained), "explained");
  EXPECT_STREQ(VerdictName(Verdict::kNotExplained), "mismatch located, not explained by the library");
}

}  // namespace
}  // namespace tribo::calibration::detail
