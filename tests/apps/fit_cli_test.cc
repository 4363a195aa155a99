// `tribocal synthesize`, `fit` and `validate` end to end on a small bed: the
// files they write, the response cache, and one message with exit code 2 and
// no result files for each kind of bad input.
#include <gtest/gtest.h>

#include <signal.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "../dem_core/hdf5_test_support.hpp"
#include "simulate_test_support.hpp"
#include "tribo/calibration/text.hpp"

namespace tribo::app::testing {
namespace {

ConfigText CalibrationBed() { return ConfigText::SmallCalibrationBed(); }

class FitCli : public ::testing::Test {
 protected:
  void SetUp() override {
    WriteText(tmp.config(), CalibrationBed().Render());
    table = (tmp.case_dir() / "table.csv").string();
    key = (tmp.case_dir() / "key.json").string();
    const RunResult r = RunTribocalCommand(
        tmp, "synthesize",
        {"-c", tmp.config().string(), "--rh", "20,50,80", "--mass", "0.03,0.05", "--time", "0.5,1", "--noise",
         "0.02", "--noise-floor", "0.001", "--seed", "4", "-o", table, "--answer-key", key, "-q"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  TempFolder tmp;
  std::string table, key;
};

TEST_F(FitCli, SynthesizeWritesATableThatSaysHowItWasMadeAndAKeyApart) {
  const std::string text = ReadText(table);
  EXPECT_EQ(text.rfind("# Synthetic: made by the full simulator, not measured.\n", 0), 0u) << text;
  EXPECT_NE(text.find("# tribocal synthesize --config "), std::string::npos);
  EXPECT_EQ(Lines(text).size(), 4u + 1u + 12u);  // comments, header, 3 x 2 x 2 rows
  const auto answer = nlohmann::json::parse(ReadText(key));
  EXPECT_EQ(answer["rh_percent"], nlohmann::json({20.0, 50.0, 80.0}));
  EXPECT_NEAR(answer["work_function_difference_eV"][1].get<double>(), 0.5, 1e-12);
}

TEST_F(FitCli, AKilledSynthesizeGoesOnFromItsFinishedRuns) {
  // Runs of 0.4 s of vibration (about 0.3 s of wall time each here), so
  // that a kill right after the first finished run lands in the second.
  const std::vector<std::string> args = {"-c", tmp.config().string(), "--rh", "20,50,80", "--mass", "0.03,0.05",
                                         "--time", "40", "--seed", "4", "-q", "--answer-key"};
  auto with = [&](const std::string& name) {
    std::vector<std::string> a = args;
    a.push_back((tmp.case_dir() / (name + ".json")).string());
    a.push_back("-o");
    a.push_back((tmp.case_dir() / (name + ".csv")).string());
    return a;
  };
  ASSERT_EQ(RunTribocalCommand(tmp, "synthesize", with("reference")).exit_code, 0);
  const fs::path runs = tmp.case_dir() / ".killed.csv.runs";  // the default folder of finished runs
  const pid_t pid = StartTribocal(tmp, "synthesize", with("killed"), "killed");
  auto finished_runs = [&] {
    int n = 0;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(runs, ec))
      if (e.path().extension() == ".csv") ++n;
    return n;
  };
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (finished_runs() == 0 && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  kill(pid, SIGKILL);
  ASSERT_EQ(Wait(pid), 128 + SIGKILL) << "synthesize ended before it was killed";
  EXPECT_FALSE(fs::exists(tmp.case_dir() / "killed.csv")) << "no table from a killed run";
  const int kept = finished_runs();
  ASSERT_GE(kept, 1);
  ASSERT_LT(kept, 6);

  const RunResult r = RunTribocalCommand(tmp, "synthesize", with("killed"));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("6 run(s), " + std::to_string(6 - kept) + " simulated, " + std::to_string(kept) +
                       " from the folder of finished runs"),
            std::string::npos)
      << r.out;
  // The rows are those of the uninterrupted run (the comments name the output).
  auto rows = [&](const std::string& name) {
    std::string out;
    for (const auto& line : Lines(ReadText(tmp.case_dir() / (name + ".csv"))))
      if (line.front() != '#') out += line + "\n";
    return out;
  };
  EXPECT_EQ(rows("killed"), rows("reference"));
  EXPECT_FALSE(fs::exists(runs)) << "the default folder of finished runs goes once the table is written";
}

TEST_F(FitCli, FitRecoversTheAnswerKeyAndReusesItsSimulations) {
  const std::string out = (tmp.root() / "fit").string();
  RunResult r = RunTribocalCommand(tmp, "fit", {table, "-c", tmp.config().string(), "-o", out, "-q", "--no-plot"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("fit: 12 readings at 3 humidities; 2 bed(s) simulated, 0 from the cache"), std::string::npos)
      << r.out;
  EXPECT_EQ(JoinNames(Entries(out)), "delta_phi_curve.csv, fit.h5, fit.json, humidity_curve.toml, humidity_curves.csv, "
                                     "predicted_curves.csv, residuals.csv, responses, work_function_fit.csv");
  const auto fit = nlohmann::json::parse(ReadText(fs::path(out) / "fit.json"));
  const auto answer = nlohmann::json::parse(ReadText(key));
  ASSERT_EQ(fit["work_function_fits"].size(), 3u);
  for (int k = 0; k < 3; ++k) {
    const auto& f = fit["work_function_fits"][k];
    const double truth = answer["work_function_difference_eV"][k].get<double>();
    const double se = f["standard_error_eV"].get<double>();
    EXPECT_GT(se, 0.0);
    EXPECT_LT(se, 0.05 * truth);
    EXPECT_NEAR(f["work_function_difference_eV"].get<double>(), truth, 4.0 * se) << "humidity " << k;
  }
  // Three humidities: every form is fitted, none has an AICc (n <= k + 1);
  // linear alone has a degree of freedom for its goodness-of-fit test, and
  // passes it, so it is chosen (fewest parameters that pass, then BIC).
  EXPECT_EQ(fit["selected_curve"], "linear") << fit["selected_curve_reason"];
  EXPECT_FALSE(fit["no_form_passes"].get<bool>());
  EXPECT_NE(r.out.find("; curve linear (fewest parameters that pass"), std::string::npos) << r.out;
  ASSERT_EQ(fit["humidity_curves"].size(), 4u);
  for (const auto& c : fit["humidity_curves"]) EXPECT_TRUE(c["aicc"].is_null());
  EXPECT_EQ(fit["config_text"].get<std::string>(), ReadText(tmp.config()));

  // fit.h5: the same figures, each dataset with its units, the inputs as root attributes.
  {
    const H5::H5File h5((fs::path(out) / "fit.h5").string(), H5F_ACC_RDONLY);
    const auto phi = test_support::ReadDataset<double>(h5, "/work_function_fit/work_function_difference_eV");
    ASSERT_EQ(phi.values.size(), 3u);
    for (int k = 0; k < 3; ++k)
      EXPECT_EQ(phi.values[k], fit["work_function_fits"][k]["work_function_difference_eV"].get<double>());
    EXPECT_EQ(test_support::UnitsOf(h5, "/work_function_fit/work_function_difference_eV"), "eV");
    EXPECT_EQ(test_support::UnitsOf(h5, "/residuals/time_s"), "s");
    EXPECT_EQ(test_support::UnitsOf(h5, "/responses/q_per_m_uC_per_kg_per_eV"), "uC/kg/eV");
    EXPECT_EQ(test_support::ReadDataset<double>(h5, "/residuals/measured_uC_per_kg").values.size(), 12u);
    EXPECT_EQ(test_support::StringAttribute(h5, "tribocal.config_text"), ReadText(tmp.config()));
    EXPECT_EQ(test_support::StringAttribute(h5, "tribocal.table_text"), ReadText(table));
  }

  // Again: both beds come from the cache, and the results are the same.
  const std::string first = ReadText(fs::path(out) / "work_function_fit.csv");
  r = RunTribocalCommand(tmp, "fit", {table, "-c", tmp.config().string(), "-o", out, "-q", "--no-plot"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("0 bed(s) simulated, 2 from the cache"), std::string::npos) << r.out;
  EXPECT_EQ(ReadText(fs::path(out) / "work_function_fit.csv"), first);
}

TEST_F(FitCli, ReplicatesWithoutSigmaFitAsTheTableWithItsSigma) {
  // Each reading q +- sigma written as two replicates q + sigma and q - sigma,
  // without a sigma column: pooled, they are q with the standard error
  // sigma again, so the fit is the original one.
  std::string replicates = "# replicates\nrh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg\n";
  bool header = false;
  for (const auto& line : Lines(ReadText(table))) {
    if (line.empty() || line[0] == '#') continue;
    if (!header) {
      header = true;
      continue;
    }
    std::vector<std::string> f;
    std::stringstream in(line);
    for (std::string x; std::getline(in, x, ',');) f.push_back(x);
    const double q = std::stod(f[3]), s = std::stod(f[4]);
    for (const double v : {q + s, q - s})
      replicates += f[0] + "," + f[1] + "," + f[2] + "," + calibration::RoundTripText(v) + "\n";
  }
  const fs::path pooled = tmp.case_dir() / "replicates.csv";
  WriteText(pooled, replicates);
  const std::string a = (tmp.root() / "a").string(), b = (tmp.root() / "b").string();
  ASSERT_EQ(RunTribocalCommand(tmp, "fit", {table, "-c", tmp.config().string(), "-o", a, "-q", "--no-plot"}).exit_code, 0);
  const RunResult r =
      RunTribocalCommand(tmp, "fit", {pooled.string(), "-c", tmp.config().string(), "-o", b, "-q", "--no-plot"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto fa = nlohmann::json::parse(ReadText(fs::path(a) / "fit.json"));
  const auto fb = nlohmann::json::parse(ReadText(fs::path(b) / "fit.json"));
  EXPECT_EQ(fb["sigma_source"].get<std::string>(),
            "the standard error of the mean of the replicates (24 readings pooled into 12 conditions, 2 each)");
  EXPECT_EQ(fa["sigma_source"].get<std::string>(), "the table's sigma_uC_per_kg column");
  for (int k = 0; k < 3; ++k) {
    const auto &x = fa["work_function_fits"][k], &y = fb["work_function_fits"][k];
    EXPECT_NEAR(y["work_function_difference_eV"].get<double>(), x["work_function_difference_eV"].get<double>(), 1e-9);
    EXPECT_NEAR(y["standard_error_eV"].get<double>(), x["standard_error_eV"].get<double>(), 1e-9);
  }
  // One reading without sigma and without a replicate: one message, no results.
  const fs::path single = tmp.case_dir() / "single.csv";
  WriteText(single, "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg\n20,0.05,1,-3\n");
  const std::string c = (tmp.root() / "c").string();
  const RunResult bad =
      RunTribocalCommand(tmp, "fit", {single.string(), "-c", tmp.config().string(), "-o", c, "-q", "--no-plot"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find(single.string() + ":2: the table has no sigma_uC_per_kg column and the reading at "
                                            "rh_percent 20, mass_loading_g 0.05, time_s 1 has no replicate; add a "
                                            "sigma_uC_per_kg column, or give --sigma-rel R"),
            std::string::npos)
      << bad.err;
  EXPECT_FALSE(fs::exists(c));
  // --sigma-rel gives it one.
  const RunResult rel = RunTribocalCommand(
      tmp, "fit", {single.string(), "-c", tmp.config().string(), "-o", c, "-q", "--no-plot", "--sigma-rel", "0.05"});
  ASSERT_EQ(rel.exit_code, 0) << rel.err;
  EXPECT_NE(nlohmann::json::parse(ReadText(fs::path(c) / "fit.json"))["sigma_source"].get<std::string>().find(
                "max(0.05 |q/m|, 0 uC/kg)"),
            std::string::npos);
}

TEST_F(FitCli, ARunLeavesNoFileOfAnEarlierOne) {
  const std::string out = (tmp.root() / "fit").string();
  ASSERT_EQ(RunTribocalCommand(tmp, "fit", {table, "-c", tmp.config().string(), "-o", out, "-q", "--no-plot"}).exit_code, 0);
  EXPECT_TRUE(fs::exists(fs::path(out) / "humidity_curves.csv"));
  // One humidity: no curves, and the earlier run's curve files go.
  const fs::path one = tmp.case_dir() / "one.csv";
  std::string text = "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n";
  for (const auto& line : Lines(ReadText(table)))
    if (line.rfind("20,", 0) == 0) text += line + "\n";
  WriteText(one, text);
  const RunResult r = RunTribocalCommand(tmp, "fit", {one.string(), "-c", tmp.config().string(), "-o", out, "-q", "--no-plot"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("no curve (one humidity)"), std::string::npos) << r.out;
  EXPECT_EQ(JoinNames(Entries(out)), "fit.h5, fit.json, predicted_curves.csv, residuals.csv, responses, work_function_fit.csv");
  // A run that fails into a folder it made leaves no folder.
  const std::string fresh = (tmp.root() / "fresh").string();
  const fs::path bad = tmp.case_dir() / "bad_rh.csv";
  WriteText(bad, "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n30,0.05,1,-0.1,0.01\n"
                 "60,0.05,0,0,0.01\n");
  EXPECT_EQ(RunTribocalCommand(tmp, "fit", {bad.string(), "-c", tmp.config().string(), "-o", fresh, "-q"}).exit_code, 2);
  EXPECT_FALSE(fs::exists(fresh));
}

TEST_F(FitCli, ValidatePredictsTheHeldOutMassLoading) {
  const std::string out = (tmp.root() / "validate").string();
  const RunResult r = RunTribocalCommand(
      tmp, "validate", {table, "-c", tmp.config().string(), "-o", out, "--holdout-mass", "0.03", "-q", "--no-plot"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(JoinNames(Entries(out)), "responses, validation.csv, validation.h5, validation.json, validation_summary.csv");
  const auto v = nlohmann::json::parse(ReadText(fs::path(out) / "validation.json"));
  ASSERT_EQ(v["conditions"].size(), 3u);  // one held-out mass at each of 3 humidities
  for (const auto& c : v["conditions"]) {
    EXPECT_EQ(c["mass_loading_g"].get<double>(), 0.03);
    EXPECT_EQ(c["fit_points"].get<int>(), 2);
    // The noise is 2 %: the held-out readings are predicted within a few sigma.
    EXPECT_LT(c["rms_normalized_error"].get<double>(), 4.0);
  }
  EXPECT_EQ(Lines(ReadText(fs::path(out) / "validation.csv")).size(), 1u + 6u);
}

TEST_F(FitCli, MpiRanksShareTheBedsAndGiveTheSameFit) {
  if (std::system("command -v mpirun > /dev/null 2>&1") != 0) GTEST_SKIP() << "mpirun is not installed";
  const std::string alone = (tmp.root() / "alone").string();
  ASSERT_EQ(RunTribocalCommand(tmp, "fit", {table, "-c", tmp.config().string(), "-o", alone, "-q", "--no-plot"}).exit_code, 0);
  const std::string shared = (tmp.root() / "shared").string();
  const fs::path log = tmp.log_dir() / "mpirun.txt";
  // As root, OpenMPI's mpirun wants to be told that this is meant; two ranks
  // on any number of cores. Under the sanitizer build, LeakSanitizer would
  // report OpenMPI's own allocations (its plugins are unloaded before the
  // report, so they cannot be suppressed by name): leak checks off here only.
  const std::string command = "LSAN_OPTIONS=detect_leaks=0 OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 "
                              "mpirun --oversubscribe -np 2 " +
                              ShellQuote(TRIBOCAL_BINARY) + " fit " + ShellQuote(table) + " -c " +
                              ShellQuote(tmp.config().string()) + " -o " + ShellQuote(shared) + " -q --no-plot > " +
                              ShellQuote(log.string()) + " 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << ReadText(log);
  const std::string out = ReadText(log);
  EXPECT_NE(out.find("fit: simulations shared over 2 MPI ranks"), std::string::npos) << out;
  EXPECT_EQ(Lines(out).size(), 3u) << out;  // rank 0 alone reports
  // Each rank simulated one of the two beds; the beds and the fit are those of one process.
  const auto record = nlohmann::json::parse(ReadText(fs::path(shared) / "fit.json"));
  ASSERT_EQ(record["responses"].size(), 2u);
  EXPECT_EQ(record["responses"][0]["rank"], 0);
  EXPECT_EQ(record["responses"][1]["rank"], 1);
  EXPECT_EQ(record["mpi_ranks"], 2);
  EXPECT_EQ(ReadText(fs::path(shared) / "work_function_fit.csv"), ReadText(fs::path(alone) / "work_function_fit.csv"));
  EXPECT_EQ(ReadText(fs::path(shared) / "residuals.csv"), ReadText(fs::path(alone) / "residuals.csv"));
}

TEST_F(FitCli, BadInputIsOneMessageAndNoResults) {
  const std::string out = (tmp.root() / "bad").string();
  auto expect_refused = [&](const std::string& command, std::vector<std::string> args, const std::string& message) {
    const RunResult r = RunTribocalCommand(tmp, command, args);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find(message), std::string::npos) << r.err;
    EXPECT_EQ(Lines(r.err).size(), 1u) << r.err;
    const auto entries = Entries(out);
    for (const auto& e : entries) EXPECT_TRUE(e == "responses") << "left behind: " << e;
  };
  const fs::path bad_table = tmp.case_dir() / "bad.csv";
  WriteText(bad_table, "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n30,0.05,1,-2,0.1\n"
                       "130,0.05,1,-2,0.1\n");
  expect_refused("fit", {bad_table.string(), "-c", tmp.config().string(), "-o", out, "-q"},
                 "tribocal: input error: " + bad_table.string() +
                     ":3: field 'rh_percent': must be in [0, 100] %, got '130'");
  const fs::path forces = tmp.case_dir() / "forces.toml";
  WriteText(forces, CalibrationBed().Set("charging", "electrostatic_forces", "true").Render());
  expect_refused("fit", {table, "-c", forces.string(), "-o", out, "-q"},
                 "charging.electrostatic_forces must be false for a fit");
  expect_refused("validate", {table, "-c", tmp.config().string(), "-o", out, "--holdout-mass", "0.04", "-q"},
                 "--holdout-mass 0.04: not a mass loading of " + table + " (it has 0.03, 0.05)");
  expect_refused("validate",
                 {table, "-c", tmp.config().string(), "-o", out, "--holdout-mass", "0.03", "--holdout-mass", "0.05", "-q"},
                 "every reading of " + table + " is held out");
  const fs::path at_start = tmp.case_dir() / "at_start.csv";
  WriteText(at_start, "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n30,0.05,1,-0.1,0.01\n"
                      "60,0.05,0,0,0.01\n");
  expect_refused("fit", {at_start.string(), "-c", tmp.config().string(), "-o", out, "-q"},
                 at_start.string() + ":3: every reading at rh_percent 60 is at time_s 0, before any charge moves");
  const fs::path far = tmp.case_dir() / "far.csv";
  WriteText(far, "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n30,0.05,1e300,-0.1,0.01\n");
  expect_refused("fit", {far.string(), "-c", tmp.config().string(), "-o", out, "-q"},
                 far.string() + ":2 with " + tmp.config().string() + ": bed of mass_loading_g 0.05: an experiment time of 1e+300 s needs");
  const fs::path full = tmp.case_dir() / "full.csv";
  WriteText(full, "rh_percent,mass_loading_g,time_s,q_per_m_uC_per_kg,sigma_uC_per_kg\n30,0.05,1,-0.1,0.01\n"
                  "30,5,1,-0.1,0.01\n");
  expect_refused("fit", {full.string(), "-c", tmp.config().string(), "-o", out, "-q"},
                 full.string() + ":3 with " + tmp.config().string() + ": bed of mass_loading_g 5 (");
  const fs::path a_file0 = tmp.case_dir() / "a_file0";
  WriteText(a_file0, "");
  expect_refused("fit", {table, "-c", tmp.config().string(), "-o", out, "--cache", (a_file0 / "c").string(), "-q"},
                 "--cache '" + (a_file0 / "c").string() + "': the response cache cannot be written there");
  expect_refused("synthesize",
                 {"-c", tmp.config().string(), "--rh", "20", "--mass", "0.05", "--time", "1", "-o",
                  (tmp.case_dir() / "same.csv").string(), "--answer-key", (tmp.case_dir() / "." / "same.csv").string()},
                 "--answer-key and --output name the same file");
  expect_refused("synthesize",
                 {"-c", tmp.config().string(), "--rh", "20,20", "--mass", "0.05", "--time", "1", "-o",
                  (tmp.case_dir() / "s.csv").string(), "--answer-key", (tmp.case_dir() / "k.json").string()},
                 "a humidity, mass loading or time is given twice");
  // An output folder under a regular file cannot be made.
  const fs::path a_file = tmp.case_dir() / "a_file";
  WriteText(a_file, "");
  const RunResult r =
      RunTribocalCommand(tmp, "fit", {table, "-c", tmp.config().string(), "-o", (a_file / "out").string(), "-q"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("is not writable"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace tribo::app::testing
