// Every concealed-effect table of data/concealed/ through `tribocal
// diagnose`, with the fidelity check of the chosen model (label slow:
// about 20 minutes on 2 cores once the bed records exist).
#include "../apps/concealed_diagnosis.hpp"

namespace tribo::app::testing {
namespace {

class ConcealedTable : public ::testing::TestWithParam<const char*> {};

TEST_P(ConcealedTable, IsDiagnosedAsItsAnswerKeySays) { CheckConcealedTable(GetParam(), true); }

// The guard of the bed's mechanics as candidates: the bundled table (the
// config's mechanics) stays clean with every one of them tried.
TEST(DiagnoseWithBedMechanics, TheBundledTableHasNoMissingPhysics) {
  const std::string source = TRIBOCAL_SOURCE_DIR;
  TempFolder tmp;
  const std::string out = (tmp.root() / "diagnosis").string();
  const RunResult r = RunTribocalCommand(
      tmp, "diagnose",
      {source + "/data/tables/default_experiment.csv", "-c", source + "/data/configs/calibration_bed.toml", "-o", out,
       "--cache", TRIBOCAL_TEST_CACHE_DIR "/diagnose_records", "--threads", "2", "-q", "--no-plot"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("diagnose: No missing physics detected"), std::string::npos) << r.out;
  const auto d = nlohmann::json::parse(ReadText(out + "/diagnosis.json"));
  int mechanics = 0;
  for (const auto& c : d["candidates"]) mechanics += c["kind"] == "mechanics";
  EXPECT_EQ(mechanics, 4);
}

INSTANTIATE_TEST_SUITE_P(All, ConcealedTable,
                         ::testing::Values("c01", "c02", "c03", "c04", "c05", "c06", "c07", "c08", "c09", "c10", "c11",
                                           "c12", "c13", "c14", "c15"));

}  // namespace
}  // namespace tribo::app::testing
