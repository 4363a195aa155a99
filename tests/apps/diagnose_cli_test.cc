// `tribocal diagnose` on concealed-effect tables of data/concealed/ (four
// mechanisms and a null table here, identified without the fidelity check;
// every table with it, and its parameters against the truth, in
// tests/slow/concealed_diagnosis_test.cc), on the bundled table, and its
// refusals.
#include "concealed_diagnosis.hpp"

namespace tribo::app::testing {
namespace {

TEST(DiagnoseCli, FindsLeakageInC01) { CheckConcealedTable("c01", false); }
TEST(DiagnoseCli, FindsAnInitialChargeInC05) { CheckConcealedTable("c05", false); }
TEST(DiagnoseCli, FindsWallAdhesionInC06) { CheckConcealedTable("c06", false); }
TEST(DiagnoseCli, FindsWallContaminationInC08) { CheckConcealedTable("c08", false); }
TEST(DiagnoseCli, AddsNothingToTheNullTableC02) { CheckConcealedTable("c02", false); }

TEST(DiagnoseCli, TheBundledTableHasNoMissingPhysics) {
  const std::string source = TRIBOCAL_SOURCE_DIR;
  TempFolder tmp;
  const std::string out = (tmp.root() / "diagnosis").string();
  const RunResult r = RunTribocalCommand(
      tmp, "diagnose",
      {source + "/data/tables/default_experiment.csv", "-c", source + "/data/configs/calibration_bed.toml", "-o", out,
       "--cache", TRIBOCAL_TEST_CACHE_DIR "/diagnose_records", "--threads", "2", "-q", "--no-plot", "--bed-mechanics",
       "none"});  // with them: tests/slow/concealed_diagnosis_test.cc
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("diagnose: No missing physics detected"), std::string::npos) << r.out;
  const auto d = nlohmann::json::parse(ReadText(out + "/diagnosis.json"));
  EXPECT_EQ(d["verdict"].get<std::string>(), "no missing physics detected");
  EXPECT_FALSE(d.contains("fidelity"));  // nothing chosen, nothing to check
  for (const char* f : {"diagnosis.txt", "diagnosis.h5", "candidates.csv", "readings.csv"})
    EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
  EXPECT_FALSE(fs::exists(out + "/fidelity.csv"));
}

TEST(DiagnoseCli, RefusesABedWithMechanismsAndWritesNothing) {
  const std::string source = TRIBOCAL_SOURCE_DIR;
  TempFolder tmp;
  const std::string out = (tmp.root() / "diagnosis").string();
  const RunResult r = RunTribocalCommand(
      tmp, "diagnose",
      {source + "/data/concealed/c01.csv", "-c", source + "/tests/data/concealed/c01.toml", "-o", out, "-q"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("diagnose takes the baseline bed; [charging.leakage]"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(DiagnoseCli, RefusesAnUnknownMechanismBeforeAnyRun) {
  const std::string source = TRIBOCAL_SOURCE_DIR;
  TempFolder tmp;
  const std::string out = (tmp.root() / "diagnosis").string(), cache = (tmp.root() / "cache").string();
  const RunResult r = RunTribocalCommand(
      tmp, "diagnose",
      {source + "/data/concealed/c01.csv", "-c", source + "/data/configs/calibration_bed.toml", "-o", out, "--cache",
       cache, "--mechanisms", "leakage,humidity", "-q"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--mechanisms: no mechanism 'humidity'; the library has leakage, wall_relaxation"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_TRUE(!fs::exists(cache) || fs::is_empty(cache));  // nothing simulated
}

TEST(DiagnoseCli, RefusesAnUnknownBedMechanicsCandidateBeforeAnyRun) {
  const std::string source = TRIBOCAL_SOURCE_DIR;
  TempFolder tmp;
  const std::string out = (tmp.root() / "diagnosis").string(), cache = (tmp.root() / "cache").string();
  const RunResult r = RunTribocalCommand(
      tmp, "diagnose",
      {source + "/data/concealed/c01.csv", "-c", source + "/data/configs/calibration_bed.toml", "-o", out, "--cache",
       cache, "--bed-mechanics", "friction,stickiness", "-q"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--bed-mechanics: no mechanics candidate 'stickiness'; there are wall_restitution, "
                       "particle_restitution, friction, capillary_bridges"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_TRUE(!fs::exists(cache) || fs::is_empty(cache));
}

TEST(DiagnoseCli, RefusesAnUnknownSigmaModeBeforeAnyRun) {
  const std::string source = TRIBOCAL_SOURCE_DIR;
  TempFolder tmp;
  const std::string out = (tmp.root() / "diagnosis").string(), cache = (tmp.root() / "cache").string();
  const RunResult r = RunTribocalCommand(
      tmp, "diagnose",
      {source + "/data/concealed/c01.csv", "-c", source + "/data/configs/calibration_bed.toml", "-o", out, "--cache",
       cache, "--sigma", "exact", "-q"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--sigma"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("exact"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_TRUE(!fs::exists(cache) || fs::is_empty(cache));
}

}  // namespace
}  // namespace tribo::app::testing
