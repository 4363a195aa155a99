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

// The mechanics candidates' grid runs are spread over MPI ranks as the bed
// records are: two ranks on an empty cache each simulate their share, and
// the diagnosis is the one a single process makes.
TEST(DiagnoseCli, MpiRanksShareTheMechanicsGridRunsAndGiveTheSameDiagnosis) {
  if (std::system("command -v mpirun > /dev/null 2>&1") != 0) GTEST_SKIP() << "mpirun is not installed";
  TempFolder tmp;
  ConfigText bed = ConfigText::SmallCalibrationBed();
  bed.Set("insertion", "z_max_m", "0.014");
  WriteText(tmp.config(), bed.Render());
  const std::string table = (tmp.case_dir() / "table.csv").string(), key = (tmp.case_dir() / "key.json").string();
  ASSERT_EQ(RunTribocalCommand(tmp, "synthesize",
                               {"-c", tmp.config().string(), "--rh", "20,60", "--mass", "0.05,0.1", "--time", "1,2",
                                "--noise", "0.02", "--seed", "5", "-o", table, "--answer-key", key, "-q"})
                .exit_code,
            0);
  const std::string alone = (tmp.root() / "alone").string(), shared = (tmp.root() / "shared").string();
  const std::vector<std::string> options = {"-q", "--no-plot", "--no-fidelity", "--bed-mechanics", "friction",
                                            "--mechanisms", "leakage"};
  std::vector<std::string> args = {table, "-c", tmp.config().string(), "-o", alone, "--cache",
                                   (tmp.root() / "cache_alone").string()};
  args.insert(args.end(), options.begin(), options.end());
  const RunResult one = RunTribocalCommand(tmp, "diagnose", args);
  ASSERT_EQ(one.exit_code, 0) << one.err;
  EXPECT_NE(one.out.find("bed mechanics: 8 grid run(s) simulated, 0 from the cache"), std::string::npos) << one.out;
  const fs::path log = tmp.log_dir() / "mpirun.txt";
  std::string command = "LSAN_OPTIONS=detect_leaks=0 OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 "
                        "mpirun --oversubscribe -np 2 " + ShellQuote(TRIBOCAL_BINARY) + " diagnose " +
                        ShellQuote(table) + " -c " + ShellQuote(tmp.config().string()) + " -o " + ShellQuote(shared) +
                        " --cache " + ShellQuote((tmp.root() / "cache_shared").string());
  for (const std::string& o : options) command += " " + o;
  command += " > " + ShellQuote(log.string()) + " 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << ReadText(log);
  const std::string out = ReadText(log);
  EXPECT_NE(out.find("diagnose: bed records and grid runs shared over 2 MPI ranks"), std::string::npos) << out;
  // Eight grid runs over both ranks (4 friction nodes x 2 mass loadings), reported once.
  EXPECT_NE(out.find("bed mechanics: 8 grid run(s) simulated, 0 from the cache"), std::string::npos) << out;
  EXPECT_EQ(ReadText(fs::path(shared) / "candidates.csv"), ReadText(fs::path(alone) / "candidates.csv"));
  EXPECT_EQ(ReadText(fs::path(shared) / "diagnosis.txt"), ReadText(fs::path(alone) / "diagnosis.txt"));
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
