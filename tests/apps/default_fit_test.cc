// The bundled default calibration (scripts/run_main.sh): `tribocal fit` on
// data/tables/default_experiment.csv, made by `tribocal synthesize` from a
// Delta phi(RH) the fit is not told, recovers it within its own standard
// errors, and `validate` predicts the held-out 0.5 g readings. The answer key
// is read here only (tests/data/default_experiment_answer_key.json).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "simulate_test_support.hpp"

namespace tribo::app::testing {
namespace {

const std::string kSource = TRIBOCAL_SOURCE_DIR;

TEST(DefaultFit, RecoversTheUnlabelledCurveAndPredictsTheHeldOutMass) {
  TempFolder tmp;
  const std::string table = kSource + "/data/tables/default_experiment.csv";
  const std::string config = kSource + "/data/configs/calibration_bed.toml";
  const std::string cache = (tmp.root() / "responses").string();
  const std::string fit_dir = (tmp.root() / "fit").string();
  RunResult r = RunTribocalCommand(
      tmp, "fit", {table, "-c", config, "-o", fit_dir, "--cache", cache, "--threads", "2", "-q", "--no-plot"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto fit = nlohmann::json::parse(ReadText(fs::path(fit_dir) / "fit.json"));
  const auto key = nlohmann::json::parse(ReadText(kSource + "/tests/data/default_experiment_answer_key.json"));
  const auto& fits = fit["work_function_fits"];
  ASSERT_EQ(fits.size(), key["rh_percent"].size());
  for (std::size_t k = 0; k < fits.size(); ++k) {
    const double truth = key["work_function_difference_eV"][k].get<double>();
    const double phi = fits[k]["work_function_difference_eV"].get<double>();
    const double se = fits[k]["standard_error_eV"].get<double>();
    EXPECT_EQ(fits[k]["rh_percent"].get<double>(), key["rh_percent"][k].get<double>());
    EXPECT_NEAR(phi, truth, 4.0 * se) << "rh " << key["rh_percent"][k];
    EXPECT_LT(se, 0.03 * truth);
    // 15 readings with 3 % noise: chi^2_14 / 14 lies in [0.3, 2.2] with probability > 0.99.
    const double chi2 = fits[k]["reduced_chi2"].get<double>();
    EXPECT_GT(chi2, 0.3);
    EXPECT_LT(chi2, 2.2);
  }
  // Five humidities: the forms of up to 3 parameters have an AICc. The
  // table's curve has a wet limit (0.18 eV at 100 %, the config's): every
  // form of up to 3 parameters fails its goodness-of-fit test, the best by
  // AICc (logistic) too, and the four-parameter logistic, which has no AICc
  // with five humidities, passes: it is chosen (fewest parameters that
  // pass, then BIC), not the monotone curve, and nothing is warned.
  ASSERT_TRUE(fit["selected_curve"].is_string());
  for (const auto& c : fit["humidity_curves"]) {
    if (c["form"] != "logistic4" && c["form"] != "gab_offset") {
      EXPECT_TRUE(c["aicc"].is_number()) << c["form"];
      EXPECT_LT(c["p_value"].get<double>(), 0.01) << c["form"];
    }
    EXPECT_NE(c["form"], "monotone");
    EXPECT_TRUE(c["bic"].is_number()) << c["form"];
  }
  EXPECT_EQ(fit["humidity_curves"][0]["form"], "logistic");
  EXPECT_FALSE(fit["no_form_passes"].get<bool>());
  EXPECT_EQ(fit["selected_curve"].get<std::string>(), "logistic4");
  EXPECT_EQ(fit["choice_criterion"].get<std::string>(), "fewest parameters that pass (p >= 0.01), then lowest BIC");
  const std::string reason = fit["selected_curve_reason"].get<std::string>();
  EXPECT_NE(reason.find(": logistic4 (4 parameters"), std::string::npos) << reason;
  EXPECT_NE(reason.find("the best by AICc, logistic (3 parameters"), std::string::npos) << reason;
  EXPECT_EQ(r.err.find("warning"), std::string::npos) << r.err;
  EXPECT_NE(r.out.find("curve logistic4 (fewest parameters that pass"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(fs::path(fit_dir) / "humidity_curve.toml"));

  const std::string validate_dir = (tmp.root() / "validate").string();
  r = RunTribocalCommand(tmp, "validate",
                         {table, "-c", config, "-o", validate_dir, "--cache", cache, "--threads", "2",
                          "--holdout-mass", "0.5", "-q", "--no-plot"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("0 bed(s) simulated, 3 from the cache"), std::string::npos) << r.out;
  const auto v = nlohmann::json::parse(ReadText(fs::path(validate_dir) / "validation.json"));
  ASSERT_EQ(v["conditions"].size(), 5u);
  for (const auto& c : v["conditions"]) {
    EXPECT_EQ(c["mass_loading_g"].get<double>(), 0.5);
    EXPECT_LT(c["rms_normalized_error"].get<double>(), 3.0) << "rh " << c["rh_percent"];
  }
}

}  // namespace
}  // namespace tribo::app::testing
