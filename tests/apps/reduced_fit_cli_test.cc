// `tribocal fit --forward-model reduced`, `--fidelity` and `--realizations`
// end to end on the small calibration bed (about 100 spheres per 0.05 g).
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "simulate_test_support.hpp"

namespace tribo::app::testing {
namespace {

// The small bed at insertion seed `seed`.
ConfigText Bed(int seed) {
  ConfigText c = ConfigText::SmallCalibrationBed();
  c.Set("insertion", "seed", std::to_string(seed)).Set("insertion", "z_max_m", "0.014");
  return c;
}

nlohmann::json FitJson(const std::string& out) { return nlohmann::json::parse(ReadText(out + "/fit.json")); }

TEST(ReducedFitCli, TheReducedModelFitsAsTheCoupledOneAndPassesItsFidelityCheck) {
  TempFolder tmp;
  WriteText(tmp.config(), Bed(1).Render());
  const std::string table = (tmp.case_dir() / "table.csv").string(), key = (tmp.case_dir() / "key.json").string();
  ASSERT_EQ(RunTribocalCommand(tmp, "synthesize",
                               {"-c", tmp.config().string(), "--rh", "20,60", "--mass", "0.05,0.1", "--time", "1,2",
                                "--noise", "0.02", "--seed", "3", "-o", table, "--answer-key", key, "-q"})
                .exit_code,
            0);
  const std::string coupled = (tmp.case_dir() / "coupled").string(), reduced = (tmp.case_dir() / "reduced").string();
  ASSERT_EQ(RunTribocalCommand(tmp, "fit", {table, "-c", tmp.config().string(), "-o", coupled, "-q", "--no-plot"}).exit_code, 0);
  const RunResult r = RunTribocalCommand(tmp, "fit", {table, "-c", tmp.config().string(), "-o", reduced, "-q", "--no-plot",
                                                      "--forward-model", "reduced", "--fidelity"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("fit: fidelity check: the forward model is"), std::string::npos) << r.out;
  const auto a = FitJson(coupled), b = FitJson(reduced);
  for (std::size_t k = 0; k < 2; ++k)
    EXPECT_NEAR(b["work_function_fits"][k]["work_function_difference_eV"].get<double>(),
                a["work_function_fits"][k]["work_function_difference_eV"].get<double>(), 1e-6);
  EXPECT_NE(b["forward_model"].get<std::string>().find("reduced"), std::string::npos);
  // The baseline replay is the DEM but for the pairs' summing between samples.
  EXPECT_LT(b["fidelity"]["rms_sigma"].get<double>(), 0.05);
  EXPECT_FALSE(b["fidelity"]["flagged"].get<bool>());
  EXPECT_TRUE(fs::exists(reduced + "/fidelity.csv"));
  // A second run reads the records from the cache.
  const RunResult again = RunTribocalCommand(
      tmp, "fit", {table, "-c", tmp.config().string(), "-o", reduced, "-q", "--no-plot", "--forward-model", "reduced"});
  EXPECT_NE(again.out.find("0 bed(s) simulated, 2 from the cache"), std::string::npos) << again.out;
}

TEST(ReducedFitCli, RealizationsCarryThePackingScatterIntoTheFit) {
  // A table made at insertion seed 7 with 0.5 % noise, fitted with the beds
  // of seed 1 (one packing), and with 6 packings (seeds 1-6) whose variance
  // is added to sigma^2: chi^2/dof well above 1 without, near 1 with it, and
  // Delta phi within 2 SE of the truth.
  TempFolder tmp;
  const std::string truth_config = (tmp.case_dir() / "seed7.toml").string();
  WriteText(truth_config, Bed(7).Render());
  WriteText(tmp.config(), Bed(1).Render());
  const std::string table = (tmp.case_dir() / "table.csv").string(), key = (tmp.case_dir() / "key.json").string();
  ASSERT_EQ(RunTribocalCommand(tmp, "synthesize",
                               {"-c", truth_config, "--rh", "20,50,80", "--mass", "0.05,0.1", "--time", "10,20,30,40",
                                "--noise", "0.005", "--noise-floor", "1e-4", "--seed", "5", "-o", table, "--answer-key",
                                key, "-q"})
                .exit_code,
            0);
  const auto answer = nlohmann::json::parse(ReadText(key));
  const std::string one = (tmp.case_dir() / "one").string(), six = (tmp.case_dir() / "six").string();
  ASSERT_EQ(RunTribocalCommand(tmp, "fit", {table, "-c", tmp.config().string(), "-o", one, "-q", "--no-plot"}).exit_code, 0);
  const RunResult r = RunTribocalCommand(
      tmp, "fit", {table, "-c", tmp.config().string(), "-o", six, "-q", "--no-plot", "--realizations", "6"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto chi2_per_dof = [](const nlohmann::json& fit) {
    double chi2 = 0.0, dof = 0.0;
    for (const auto& f : fit["work_function_fits"]) {
      chi2 += f["chi2"].get<double>();
      dof += f["num_points"].get<double>() - 1.0;
    }
    return chi2 / dof;
  };
  const auto a = FitJson(one), b = FitJson(six);
  const double without = chi2_per_dof(a), with = chi2_per_dof(b);
  std::printf("chi2/dof: one packing %.2f, six packings with their variance %.2f\n", without, with);
  EXPECT_GT(without, 2.0);
  EXPECT_LT(with, 2.0);
  EXPECT_GT(with, 0.3);
  for (std::size_t k = 0; k < 3; ++k) {
    const double fitted = b["work_function_fits"][k]["work_function_difference_eV"].get<double>();
    const double se = b["work_function_fits"][k]["standard_error_eV"].get<double>();
    const double truth = answer["work_function_difference_eV"][k].get<double>();
    std::printf("RH %g: fitted %.4f +- %.4f eV, truth %.4f (one packing: %.4f +- %.4f)\n",
                answer["rh_percent"][k].get<double>(), fitted, se, truth,
                a["work_function_fits"][k]["work_function_difference_eV"].get<double>(),
                a["work_function_fits"][k]["standard_error_eV"].get<double>());
    EXPECT_LT(std::abs(fitted - truth), 2.0 * se) << "RH " << answer["rh_percent"][k];
  }
  EXPECT_EQ(b["realizations"].get<int>(), 6);
}

}  // namespace
}  // namespace tribo::app::testing
