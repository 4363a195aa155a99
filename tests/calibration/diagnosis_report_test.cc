// The diagnosis in words (detail/diagnosis_report.hpp): the location of a
// mismatch, a fit's parameters, and the signatures taken from the registry.
#include "tribo/calibration/detail/diagnosis_report.hpp"

#include <gtest/gtest.h>

#include <limits>

#include "tribo/dem/charge_mechanisms.hpp"

namespace tribo::calibration::detail {
namespace {

TEST(DiagnosisReportText, NumbersAndRanges) {
  EXPECT_EQ(Num(0.123456), "0.123");
  EXPECT_EQ(Num(1234.5, 2), "1.2e+03");
  EXPECT_EQ(RangeText({50.0}, " %"), "50 %");
  EXPECT_EQ(RangeText({90.0, 10.0, 50.0, 10.0}, " %"), "10, 50, 90 %");
}

TEST(DiagnosisReportText, TheLocationNamesTheCellsBeyondThreeSigma) {
  ExperimentTable t;
  for (const double mass : {0.1, 0.2})
    for (const double time : {1.0, 2.0, 4.0}) {
      Measurement m;
      m.rh_percent = 50.0;
      m.mass_loading_g = mass;
      m.time_s = time;
      m.q_per_m_uC_per_kg = -time;
      m.sigma_uC_per_kg = 0.1;
      t.rows.push_back(m);
    }
  const Layout L = MakeLayout(t);
  auto cell = [](double mass, const char* phase, double z, double relative) {
    ResidualCell c;
    c.rh_percent = 50.0;
    c.mass_loading_g = mass;
    c.phase = phase;
    c.readings = 1;
    c.z = z;
    c.mean_relative = relative;
    return c;
  };
  const std::vector<ResidualCell> map = {cell(0.1, "start", 0.5, 0.01), cell(0.1, "plateau", -5.0, -0.12),
                                         cell(0.2, "start", 0.2, 0.0), cell(0.2, "plateau", -4.0, -0.08)};
  EXPECT_EQ(LocationText(L, map),
            "On the plateau at RH 50 %, the model's |q/m| is below the readings by 8.0-12 % of the series' largest "
            "reading at every mass loading; the start readings agree.");
  EXPECT_EQ(LocationText(L, {cell(0.1, "start", 1.0, 0.0)}), "");
}

TEST(DiagnosisReportText, ParametersAndDeltaPhi) {
  CandidateFit f;
  f.rh_percent = {20.0, 60.0};
  f.delta_phi_eV = {0.8, 0.51234};
  f.delta_phi_se_eV = {0.01, std::numeric_limits<double>::quiet_NaN()};
  FittedParameter p;
  p.mechanism = "leakage";
  p.name = "time_constant_s";
  p.rh_percent = 20.0;
  p.value = 4.0;
  p.standard_error = 0.5;
  f.parameters.push_back(p);
  p.rh_percent = 60.0;
  p.at_bound = true;
  p.lower = 0.1;
  p.upper = 1e7;
  f.parameters.push_back(p);
  EXPECT_EQ(ParameterText(f),
            "leakage.time_constant_s at RH 20 % = 4 +- 0.5; leakage.time_constant_s at RH 60 % = 4 (at the bound of "
            "[0.1, 1e+07]: not resolved)");
  EXPECT_EQ(DeltaPhiText(f), "0.8 +- 0.01, 0.5123 eV at RH 20, 60 %");
  EXPECT_EQ(ParameterText(CandidateFit{}), "no parameters");
}

TEST(DiagnosisReportText, DiagnosisTxtGivesTheLocationOnce) {
  // A mismatch the library does not explain: the location paragraph stands
  // on its own line, and the reasoning does not repeat it.
  DiagnosisReport r;
  r.verdict = Verdict::kNotExplained;
  r.location = "the readings at RH 50 %, 1 g, plateau lie below the model (z 4.2)";
  CandidateFit c;
  c.name = "leakage";
  c.rh_percent = {50.0};
  c.delta_phi_eV = {0.5};
  c.delta_phi_se_eV = {0.01};
  c.readings = 10;
  c.fitted = 2;
  c.chi2 = 40.0;
  r.baseline = c;
  r.baseline.name = "baseline";
  r.candidates = {c};
  const Layout layout;
  const Detection detection{true, 1e-4, 1};
  ExplainVerdict(layout, detection, 0, DiagnosisOptions{}, r);
  std::string text;
  for (const auto& line : ReportLines("t.csv", r, detection, DiagnosisOptions{})) text += line + "\n";
  std::size_t count = 0;
  for (std::size_t at = text.find(r.location); at != std::string::npos; at = text.find(r.location, at + 1)) ++count;
  EXPECT_EQ(count, 1u) << text;
  EXPECT_NE(text.find("Location: " + r.location), std::string::npos) << text;
}

TEST(DiagnosisReportText, TheSignatureComesFromTheRegistry) {
  for (const auto& spec : dem::MechanismRegistry()) EXPECT_EQ(SignatureOf(spec.keyword), spec.signature);
  EXPECT_EQ(SignatureOf("magic"), "magic");
  EXPECT_EQ(SignatureOf("leakage").rfind("charge leaks off the particles", 0), 0u);
}

}  // namespace
}  // namespace tribo::calibration::detail
